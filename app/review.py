"""Review state: proposals plus the journal's decisions, replayed; the operations a reviewer has.

The state is never stored on its own: it is the proposals (detections.json) with every decision of the
journal applied in order. Two browsers editing one element both write decisions; the later one (by journal
sequence) wins and both stay in the journal. Every operation decides inside the journal's write transaction,
on the state with every decision stored before it (by any process) applied, so nothing is decided on a stale
view and two processes never give two new elements one id.

Undo and redo follow a per-reviewer linear history, as in collaborative editors where each person's Undo is
their own (one history per reviewer and target: the detections and the ground truth have one each):
- Undo takes back the reviewer's latest step still in effect; Redo re-applies the latest one they took back,
  until they make a new decision: a new decision clears their redo, as in any editor. A step is one
  operation: one decision, or all the decisions of one transaction (opening a truth file replaces every
  truth object; one Undo restores them all).
- Undo and redo are decisions in the journal (`undo` / `redo`, naming the decision in `undoes`), and the
  histories are derived by the replay (memory only caches it), so every process on the project knows what
  each reviewer's Undo and Redo will do next, after a restart too.
- Other reviewers' decisions are not in a reviewer's history and their undo / redo never move it.
- Undo sets back only what the decision changed, and only where the element still holds what the decision
  made of it: a colleague's later edit wins (their relabel survives your undo of a confirm; their reject
  survives your undo of your own confirm). Undoing an add removes the element, undoing a delete restores it;
  an element a colleague deleted meanwhile stays deleted. Redo is the same rule the other way. A step whose
  effect a colleague has already overwritten is still recorded, so the history moves on.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, assert_never

import numpy as np
from pydantic import ValidationError

from app.store import Action, Change, Decision, Element, JournalWriter, ReviewStore, Target
from pipeline.errors import AsisError, describe
from pipeline.finishes.record import FloorFinishes, WallFinishes
from pipeline.finishes.review import Correction, apply_corrections, on_floor
from pipeline.geometry import WallFrame, in_plane_distance
from pipeline.models import Detection

MERGE_DISTANCE_M = 0.05
Step = Literal["undo", "redo"]
BatchAction = Literal["add", "load"]


class ReviewError(AsisError):
    """An operation that does not apply (unknown element, nothing to undo)."""


@dataclass
class _History:
    """One reviewer's linear history, as the journal has it so far, in steps: a step is one user action, the
    decisions of one transaction (one decision, or every truth object of an opened truth file)."""

    done: list[list[Decision]] = field(default_factory=list)
    """Their steps in effect, oldest first: Undo takes back the last."""
    undone: list[list[Decision]] = field(default_factory=list)
    """Steps they took back since their last new one, oldest first: Redo re-applies the last."""
    _last: int | None = None
    """The batch of the last decision taken in, to gather one transaction's decisions into one step."""

    def take(self, decision: Decision) -> None:
        continues = decision.batch is not None and decision.batch == self._last
        self._last = decision.batch
        match decision.action:
            case "undo":
                _shift(decision.undoes, self.done, self.undone, continues)
            case "redo":
                _shift(decision.undoes, self.undone, self.done, continues)
            case "confirm" | "reject" | "relabel" | "move" | "resize" | "add" | "delete" | "load":
                if continues:
                    self.done[-1].append(decision)
                else:
                    self.done.append([decision])
                    self.undone.clear()
            case unexpected:
                assert_never(unexpected)


class Review:
    """The reviewed detections (or truth objects) of one project."""

    def __init__(self, store: ReviewStore, proposals: list[Detection], walls: list[dict],
                 target: Target = "detection") -> None:
        self.store, self.walls, self.target = store, {w["id"]: w for w in walls}, target
        self._lock = threading.RLock()  # rebase holds it across its own refresh
        self._base: dict[str, Element] = {d.id: _element(d) for d in proposals}
        self._reset()
        self.refresh()

    def rebase(self, proposals: list[Detection], walls: list[dict] | None = None, *,
               keep_decided: bool = True) -> None:
        """Take a new pipeline run's proposals, on its `walls` when given (a run after a new scan may find
        other walls: moves and adds then use the new frames); elements already decided keep their id and
        decisions. Without `keep_decided` the proposals replace the old ones as they are (the ground truth,
        put on the new walls)."""
        with self._lock:
            current = self.elements()
            if walls is not None:
                self.walls = {w["id"]: w for w in walls}
            if keep_decided:
                decided_ids = {d.id for d in current if d.status in ("confirmed", "rejected")}
                merged = merge_proposals(current, proposals, self.walls)
                base = {d.id: self._base[d.id] for d in merged if d.id in decided_ids and d.id in self._base}
                base |= {d.id: _element(d) for d in merged if d.id not in decided_ids}
            else:
                base = {d.id: _element(d) for d in proposals}
            self._base = base
            self._reset()
            self.refresh()

    def proposals(self) -> list[Detection]:
        """The proposals the journal is replayed on (what the pipeline last proposed, and kept decisions)."""
        with self._lock:
            return [Detection.model_validate(e) for e in self._base.values()]

    @property
    def last_seq(self) -> int:
        """The last decision of this target applied: it changes whenever the state may have."""
        return self._applied

    # reading
    def refresh(self) -> bool:
        """Apply decisions written since the last look (by this or another thread or process); True if any."""
        with self._lock:
            return self._catch_up(self.store.decisions(self._applied, self.target))

    def elements(self, wall: str | None = None) -> list[Detection]:
        """The current elements (of one wall, if given), best score first, with every stored decision."""
        self.refresh()
        with self._lock:
            found = [Detection.model_validate(e) for e in self._elements.values() if wall in (None, e["wall"])]
        return sorted(found, key=lambda d: (-d.score, d.id))

    def get(self, element: str) -> Detection:
        """One current element; ReviewError if it does not exist (any more)."""
        self.refresh()
        with self._lock:
            return Detection.model_validate(self._current(element))

    def next_undo(self, reviewer: str) -> Decision | None:
        """The decision `reviewer`'s Undo would take back (None: nothing to undo), e.g. for the button."""
        self.refresh()
        with self._lock:
            steps = self._history(reviewer).done
            return steps[-1][-1] if steps else None

    def next_redo(self, reviewer: str) -> Decision | None:
        """The decision `reviewer`'s Redo would re-apply (None: nothing to redo)."""
        self.refresh()
        with self._lock:
            steps = self._history(reviewer).undone
            return steps[-1][-1] if steps else None

    # deciding
    def confirm(self, reviewer: str, element: str) -> Decision:
        """Each operation stores one decision durably before it returns (JournalError if it cannot)."""
        return self._change(reviewer, element, "confirm", status="confirmed")

    def reject(self, reviewer: str, element: str) -> Decision:
        return self._change(reviewer, element, "reject", status="rejected")

    def relabel(self, reviewer: str, element: str, kind: str) -> Decision:
        return self._change(reviewer, element, "relabel", type=kind)

    def move(self, reviewer: str, element: str, u: float, v: float) -> Decision:
        """Move in the wall plane: the centre follows from the wall frame of the element's wall."""
        def plan(_: JournalWriter) -> list[Change]:
            before = self._current(element)
            if before["wall"] is None:
                raise ReviewError(f"{element} stands on the floor: it has no wall plane to move in")
            centre = self._centre(before["wall"], u, v)
            changes = {"u": round(u, 4), "v": round(v, 4), "center": [round(c, 6) for c in centre]}
            return [(element, "move", before, _valid(before | changes), None)]

        return self._decide(reviewer, plan)[0]

    def edit_box(self, reviewer: str, element: str, x: float, y: float, yaw_deg: float,
                 size: tuple[float, float, float]) -> Decision:
        """A free-standing object's box corrected: centre (x, y) in plan (world metres), yaw, and size (its x,
        y and Z); it keeps standing where it stood (the bottom stays). A `move` decision when only the place
        or the turn changed, `resize` when the size did: the journal's actions, so its schema is unchanged."""
        def plan(_: JournalWriter) -> list[Change]:
            before = self._current(element)
            if before["wall"] is None and before.get("box") is not None:
                old = before["box"]
                bottom = old["center"][2] - old["size"][2] / 2
                centre = [round(x, 4), round(y, 4), round(bottom + size[2] / 2, 4)]
                sides = [round(s, 4) for s in size]
                box = {"center": centre, "size": sides, "yaw_deg": round(yaw_deg, 2)}
                action: Action = "move" if sides == [round(s, 4) for s in old["size"]] else "resize"
                changes = {"box": box, "center": centre, "width": sides[0], "height": sides[2]}
                return [(element, action, before, _valid(before | changes), None)]
            raise ReviewError(f"{element} hangs on a wall: move it in its wall plane, resize its width and height")

        return self._decide(reviewer, plan)[0]

    def resize(self, reviewer: str, element: str, width: float, height: float) -> Decision:
        if not (width > 0 and height > 0):
            raise ReviewError("width and height must be positive")
        if self.get(element).wall is None:
            raise ReviewError(f"{element} stands on the floor: correct its box (size along x, y and Z)")
        return self._change(reviewer, element, "resize", width=width, height=height)

    def add(self, reviewer: str, kind: str, wall_id: str, u: float, v: float, width: float, height: float
            ) -> Decision:
        """A missing element, confirmed; its id `m-NNNNNN` is the sequence number of its own decision, taken
        inside the write transaction, so it is unique whatever other processes add at the same time."""
        centre = self._centre(wall_id, u, v)

        def plan(journal: JournalWriter) -> list[Change]:
            identifier = f"m-{journal.next_seq():06d}"
            element = _valid({"id": identifier, "type": kind, "wall": wall_id, "center": centre, "u": u,
                              "v": v, "width": width, "height": height, "score": 1.0, "alpha": 1.0,
                              "source": "both", "status": "confirmed"})
            return [(identifier, "add", None, element, None)]

        return self._decide(reviewer, plan)[0]

    def delete(self, reviewer: str, element: str) -> Decision:
        return self._decide(reviewer, lambda _: [(element, "delete", self._current(element), None, None)])[0]

    def put_all(self, reviewer: str, action: BatchAction, elements: list[Detection], *,
                replace: bool = False) -> list[Decision]:
        """Add (or overwrite) many elements in one transaction; with `replace`, every other element is deleted
        in the same transaction (opening a truth file)."""
        incoming = {e.id: _element(e) for e in elements}

        def plan(_: JournalWriter) -> list[Change]:
            current = self._elements
            changes: list[Change] = [(ident, "delete", before, None, None) for ident, before in current.items()
                                     if replace and ident not in incoming]
            changes += [(ident, action, current.get(ident), after, None) for ident, after in incoming.items()
                        if current.get(ident) != after]
            return changes

        return self._decide(reviewer, plan)

    def undo(self, reviewer: str) -> Decision:
        """Take back this reviewer's latest decision still in effect (see the module docstring)."""
        return self.undo_or_redo(reviewer, "undo")

    def redo(self, reviewer: str) -> Decision:
        """Re-apply the decision this reviewer took back last, unless they decided something new since."""
        return self.undo_or_redo(reviewer, "redo")

    def undo_or_redo(self, reviewer: str, step: Step) -> Decision:
        """Undo or redo by name (one button handler for both); a step of several decisions (an opened truth
        file) is undone or redone whole, in one transaction. Returns the last decision written."""
        def plan(_: JournalWriter) -> list[Change]:
            history = self._history(reviewer)
            match step:
                case "undo":
                    if not history.done:
                        raise ReviewError("nothing to undo")
                    originals = [(d, d.after, d.before) for d in reversed(history.done[-1])]
                case "redo":
                    if not history.undone:
                        raise ReviewError("nothing to redo")
                    originals = [(d, d.before, d.after) for d in history.undone[-1]]
                case unexpected:
                    assert_never(unexpected)
            working = dict(self._elements)
            changes: list[Change] = []
            for original, old, new in originals:
                current = working.get(original.element)
                after = _reapply(current, old, new)
                changes.append((original.element, step, current, after, original.seq))
                working.pop(original.element, None)
                if after is not None:
                    working[original.element] = after
            return changes

        return self._decide(reviewer, plan)[-1]

    # inside
    def _change(self, reviewer: str, element: str, action: Literal["confirm", "reject", "relabel", "resize"],
                **changes: object) -> Decision:
        def plan(_: JournalWriter) -> list[Change]:
            before = self._current(element)
            return [(element, action, before, _valid(before | changes), None)]

        return self._decide(reviewer, plan)[0]

    def _decide(self, reviewer: str, plan: Callable[[JournalWriter], list[Change]]) -> list[Decision]:
        """Plan and store decisions in one write transaction, on the state with everything stored before it
        applied; the state shows them only once they are committed (a failed write leaves it as it was)."""
        if not reviewer.strip():
            raise ReviewError("a reviewer name is needed for every decision")
        with self._lock:
            with self.store.transaction() as journal:
                self._catch_up(journal.decisions(self._applied, self.target))
                written = [journal.append(reviewer, self.target, change) for change in plan(journal)]
            self._catch_up(written)
            return written

    def _catch_up(self, decisions: list[Decision]) -> bool:
        for decision in decisions:
            if decision.after is None:
                self._elements.pop(decision.element, None)
            else:
                self._elements[decision.element] = decision.after
            self._history(decision.reviewer).take(decision)
            self._applied = decision.seq
        return bool(decisions)

    def _reset(self) -> None:
        """Back to the proposals alone, to replay the whole journal on them."""
        self._elements: dict[str, Element] = dict(self._base)
        self._histories: dict[str, _History] = {}
        self._applied = 0

    def _history(self, reviewer: str) -> _History:
        return self._histories.setdefault(reviewer, _History())

    def _current(self, element: str) -> Element:
        if element not in self._elements:
            raise ReviewError(f"no element {element!r}")
        return self._elements[element]

    def _centre(self, wall_id: str, u: float, v: float) -> list[float]:
        wall = self.walls.get(wall_id)
        if wall is None:
            raise ReviewError(f"no wall {wall_id!r}")
        return [float(c) for c in WallFrame.from_wall(wall).to_world(u, v)]


def _element(detection: Detection) -> Element:
    """As the journal stores it (JSON types: lists, not tuples), so states compare equal after a replay."""
    return detection.model_dump(mode="json")


def _valid(element: Element) -> Element:
    """The element if it is a valid detection, in stored form; a ReviewError saying why if not."""
    try:
        return _element(Detection.model_validate(element))
    except ValidationError as error:
        raise ReviewError(describe(error)) from None


def _reapply(current: Element | None, old: Element | None, new: Element | None) -> Element | None:
    """The change `old` → `new` applied to `current`, where `current` still holds what `old` had: the fields
    that changed, unless someone changed them since (see the module docstring)."""
    if new is None:
        return None
    if current is None:
        return new if old is None else None
    if old is None:
        return current
    return current | {key: value for key, value in new.items()
                      if old.get(key) != value and current.get(key) == old.get(key)}


def _shift(seq: int | None, source: list[list[Decision]], destination: list[list[Decision]],
           continues: bool) -> None:
    """Move decision `seq` from its step in `source` (the last step, normally) to `destination`: into its
    last step when the undo or redo continues one transaction, as a new step otherwise."""
    for steps_back, group in enumerate(reversed(source)):
        found = next((d for d in group if d.seq == seq), None)
        if found is None:
            continue
        group.remove(found)
        if not group:
            del source[len(source) - 1 - steps_back]
        if continues and destination:
            destination[-1].append(found)
            destination[-1].sort(key=lambda d: d.seq)
        else:
            destination.append([found])
        return


def merge_proposals(previous: list[Detection], proposals: list[Detection], walls: dict[str, dict]
                    ) -> list[Detection]:
    """New proposals, except where one re-finds an element already decided: that keeps its id and decision.

    A re-proposal matches a confirmed or rejected element on the same wall within 50 mm (in the plane).
    """
    decided = [d for d in previous if d.status in ("confirmed", "rejected")]
    merged = list(decided)
    for proposal in proposals:
        wall = walls.get(proposal.wall) if proposal.wall is not None else None  # free-standing: straight distance
        centre = np.asarray(proposal.center)
        if not any(old.wall == proposal.wall
                   and in_plane_distance(centre, np.asarray(old.center), wall) <= MERGE_DISTANCE_M
                   for old in decided):
            merged.append(proposal)
    return merged


def reviewed_finishes(finishes: list[WallFinishes], store: ReviewStore) -> list[WallFinishes]:
    """A detections file's finish regions with the journal's finish corrections replayed, wall by wall."""
    corrections: dict[str, list[Correction]] = {}
    for stored in store.finish_corrections():
        corrections.setdefault(stored.wall, []).append(stored.correction)
    return [apply_corrections(wall, corrections.get(wall.wall, [])) for wall in finishes]


def reviewed_floors(floors: list[FloorFinishes], store: ReviewStore) -> list[FloorFinishes]:
    """A detections file's floor finish regions with the journal's floor corrections replayed, storey by
    storey."""
    corrections = [stored.correction for stored in store.floor_corrections()]
    return [apply_corrections(floor, on_floor(floor, corrections)) for floor in floors]
