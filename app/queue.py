"""The review queue: which element a reviewer should look at next, over every wall (issue 14).

A reviewer's time is best spent where the pipeline is least sure. The queue orders elements by the margin of
their type decision — the probability of the chosen type minus that of the strongest competitor, the
runner-up type or "none of these" (what the score leaves unexplained) — smallest first, as active-learning
tools order their queries.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal, get_args

from pipeline.models import UNKNOWN, Detection

StatusFilter = Literal["open", "all", "confirmed", "rejected"]
STATUS_FILTERS: tuple[str, ...] = get_args(StatusFilter)
ANY_TYPE = "any type"


def margin(detection: Detection) -> float:
    """Probability of the chosen type minus that of its strongest competitor, in [-1, 1]; 0 for an `unknown`
    object, whose type no one has decided yet (a reviewer labels it), so it comes before confident proposals."""
    if detection.type == UNKNOWN:
        return 0.0
    runner_up = max((a.score for a in detection.alternatives), default=0.0)
    unexplained = 1.0 - detection.score - sum(a.score for a in detection.alternatives)
    return detection.score - max(runner_up, unexplained)


@dataclass(frozen=True)
class QueueFilter:
    """What a reviewer chose to see; values come from the browser and are checked here."""

    status: str = "open"
    type: str = ANY_TYPE
    score_range: tuple[float, float] = (0.0, 1.0)

    def admits(self, detection: Detection) -> bool:
        status = self.status if self.status in STATUS_FILTERS else "open"
        if status == "open" and detection.status != "proposed":
            return False
        if status in ("confirmed", "rejected") and detection.status != status:
            return False
        if self.type not in (ANY_TYPE, detection.type):
            return False
        low, high = sorted(self.score_range)
        return low - 1e-9 <= detection.score <= high + 1e-9


def queue(elements: Iterable[Detection], chosen: QueueFilter, wall: str | None = None) -> list[Detection]:
    """The elements `chosen` admits (on `wall`, or every wall), least certain first; ties by wall and id, so
    the order is stable between refreshes."""
    admitted = [d for d in elements if (wall is None or d.wall == wall) and chosen.admits(d)]
    return sorted(admitted, key=lambda d: (round(margin(d), 6), place(d), d.id))


def place(detection: Detection) -> str:
    """Where a reviewer finds the element: its wall, or "floor" for a free-standing object (no wall)."""
    return detection.wall if detection.wall is not None else "floor"


@dataclass(frozen=True)
class Progress:
    reviewed: int
    total: int

    def __str__(self) -> str:
        return f"{self.reviewed} of {self.total} reviewed"


def progress(elements: Iterable[Detection], wall: str | None = None) -> Progress:
    """How many elements (of `wall`, or all) a reviewer has confirmed or rejected."""
    listed = [d for d in elements if wall is None or d.wall == wall]
    return Progress(sum(d.status != "proposed" for d in listed), len(listed))
