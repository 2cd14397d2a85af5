"""Review state: proposals plus the journal's decisions, replayed; the operations a reviewer has.

The state is never stored on its own: it is the proposals (detections.json) with every decision of the
journal applied in order. Two browsers editing one element both write decisions; the later one (by journal
sequence) wins and both stay in the journal. Undo writes a decision restoring the element's `before`;
redo re-applies what was undone.
"""

from __future__ import annotations

import threading

from app.store import Decision, ReviewStore, Target
from pipeline.errors import AsisError
from pipeline.geometry import WallFrame, in_plane_distance
from pipeline.models import Detection

MERGE_DISTANCE_M = 0.05


class ReviewError(AsisError):
    """An operation that does not apply (unknown element, nothing to undo)."""


class Review:
    """The reviewed detections (or truth objects) of one project."""

    def __init__(self, store: ReviewStore, proposals: list[Detection], walls: list[dict],
                 target: Target = "detection") -> None:
        self.store, self.walls, self.target = store, {w["id"]: w for w in walls}, target
        self._lock = threading.RLock()  # rebase holds it across its own refresh
        self._base = {d.id: d.model_dump() for d in proposals}
        self._elements: dict[str, dict] = dict(self._base)
        self._applied = 0
        self._undone: list[Decision] = []
        self.refresh()

    def rebase(self, proposals: list[Detection]) -> None:
        """Take a new pipeline run's proposals; elements already decided keep their id and decisions."""
        with self._lock:
            current = self.elements()
            decided_ids = {d.id for d in current if d.status in ("confirmed", "rejected")}
            merged = merge_proposals(current, proposals, self.walls)
            base = {d.id: self._base[d.id] for d in merged if d.id in decided_ids and d.id in self._base}
            base |= {d.id: d.model_dump() for d in merged if d.id not in decided_ids}
            self._base, self._elements, self._applied = base, dict(base), 0
            self.refresh()

    def proposals(self) -> list[Detection]:
        """The proposals the journal is replayed on (what the pipeline last proposed, and kept decisions)."""
        with self._lock:
            return [Detection.model_validate(e) for e in self._base.values()]

    @property
    def last_seq(self) -> int:
        return self._applied

    # reading
    def refresh(self) -> bool:
        """Apply decisions written since the last look (by this or another server thread); True if any."""
        with self._lock:
            new = [d for d in self.store.decisions(self._applied) if d.target == self.target]
            for decision in new:
                self._apply(decision)
            if new:
                self._applied = new[-1].seq
            return bool(new)

    def elements(self, wall: str | None = None) -> list[Detection]:
        self.refresh()
        with self._lock:
            found = [Detection.model_validate(e) for e in self._elements.values() if wall in (None, e["wall"])]
        return sorted(found, key=lambda d: (-d.score, d.id))

    def get(self, element: str) -> Detection:
        self.refresh()
        with self._lock:
            if element not in self._elements:
                raise ReviewError(f"no element {element!r}")
            return Detection.model_validate(self._elements[element])

    # deciding
    def confirm(self, reviewer: str, element: str) -> Decision:
        return self._change(reviewer, element, "confirm", status="confirmed")

    def reject(self, reviewer: str, element: str) -> Decision:
        return self._change(reviewer, element, "reject", status="rejected")

    def relabel(self, reviewer: str, element: str, kind: str) -> Decision:
        return self._change(reviewer, element, "relabel", type=kind)

    def move(self, reviewer: str, element: str, u: float, v: float) -> Decision:
        """Move in the wall plane: the centre follows from the wall frame."""
        current = self.get(element)
        wall = self.walls[current.wall]
        centre = WallFrame.from_wall(wall).to_world(u, v)
        return self._change(reviewer, element, "move", u=round(u, 4), v=round(v, 4),
                            center=[round(float(c), 6) for c in centre])

    def resize(self, reviewer: str, element: str, width: float, height: float) -> Decision:
        if width <= 0 or height <= 0:
            raise ReviewError("width and height must be positive")
        return self._change(reviewer, element, "resize", width=width, height=height)

    def add(self, reviewer: str, kind: str, wall_id: str, u: float, v: float, width: float, height: float
            ) -> Decision:
        wall = self.walls.get(wall_id)
        if wall is None:
            raise ReviewError(f"no wall {wall_id!r}")
        centre = WallFrame.from_wall(wall).to_world(u, v)
        identifier = f"m-{len(self.store.decisions()) + 1:06d}"
        element = Detection(id=identifier, type=kind, wall=wall_id, center=tuple(float(c) for c in centre), u=u,
                            v=v, width=width, height=height, score=1.0, alpha=1.0, source="both",
                            status="confirmed").model_dump()
        return self._write(reviewer, identifier, "add", None, element)

    def delete(self, reviewer: str, element: str) -> Decision:
        before = self.get(element).model_dump()
        return self._write(reviewer, element, "delete", before, None)

    def put_all(self, reviewer: str, action: str, elements: list[Detection], *, replace: bool = False
                ) -> list[Decision]:
        """Add (or overwrite) many elements in one transaction; with `replace`, every other element is deleted
        in the same transaction (opening a truth file)."""
        if not reviewer.strip():
            raise ReviewError("a reviewer name is needed for every decision")
        current = {d.id: d.model_dump() for d in self.elements()}
        incoming = {e.id: e.model_dump() for e in elements}
        changes = [(ident, "delete", before, None, None) for ident, before in current.items()
                   if replace and ident not in incoming]
        changes += [(ident, action, current.get(ident), after, None) for ident, after in incoming.items()
                    if current.get(ident) != after]
        decisions = self.store.record_all(reviewer, self.target, changes) if changes else []
        self.refresh()
        return decisions

    def undo(self, reviewer: str) -> Decision:
        """Undo this reviewer's latest decision that is not itself undone."""
        self.refresh()
        mine = [d for d in self.store.decisions() if d.target == self.target and d.reviewer == reviewer]
        undone = {d.undoes for d in mine if d.undoes is not None and d.action == "undo"}
        redone = {d.undoes for d in mine if d.undoes is not None and d.action == "redo"}
        for decision in reversed(mine):
            if decision.action == "undo" or (decision.seq in undone and decision.seq not in redone):
                continue
            result = self._write(reviewer, decision.element, "undo", decision.after, decision.before,
                                 undoes=decision.seq)
            self._undone.append(decision)
            return result
        raise ReviewError("nothing to undo")

    def redo(self, reviewer: str) -> Decision:
        while self._undone:
            decision = self._undone.pop()
            if decision.reviewer == reviewer:
                return self._write(reviewer, decision.element, "redo", decision.before, decision.after,
                                   undoes=decision.seq)
        raise ReviewError("nothing to redo")

    def _change(self, reviewer: str, element: str, action: str, **changes: object) -> Decision:
        before = self.get(element).model_dump()
        after = dict(before) | changes
        Detection.model_validate(after)
        return self._write(reviewer, element, action, before, after)

    def _write(self, reviewer: str, element: str, action: str, before: dict | None, after: dict | None,
               undoes: int | None = None) -> Decision:
        if not reviewer.strip():
            raise ReviewError("a reviewer name is needed for every decision")
        decision = self.store.record(reviewer, self.target, element, action, before, after, undoes)
        self.refresh()
        return decision

    def _apply(self, decision: Decision) -> None:
        if decision.after is None:
            self._elements.pop(decision.element, None)
        else:
            self._elements[decision.element] = decision.after


def merge_proposals(previous: list[Detection], proposals: list[Detection], walls: dict[str, dict]
                    ) -> list[Detection]:
    """New proposals, except where one re-finds an element already decided: that keeps its id and decision.

    A re-proposal matches a confirmed or rejected element on the same wall within 50 mm (in the plane).
    """
    decided = [d for d in previous if d.status in ("confirmed", "rejected")]
    merged = list(decided)
    for proposal in proposals:
        wall = walls.get(proposal.wall)
        if not any(old.wall == proposal.wall and in_plane_distance(proposal.center, old.center, wall)
                   <= MERGE_DISTANCE_M for old in decided):
            merged.append(proposal)
    return merged
