"""Review logic without a browser: journal replay, undo/redo, two reviewers, re-proposals, kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path
from typing import Literal, assert_never, get_args

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.review import Review, ReviewError, merge_proposals
from app.store import Decision, ReviewStore
from pipeline.models import Detection

WALL = {"id": "W1", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 5,
        "height": 2.7}


def _proposal(ident: str, x: float, kind: str = "socket_1gang", score: float = 0.8) -> Detection:
    return Detection(id=ident, type=kind, wall="W1", center=(x, 0.0, 0.3), u=x, v=0.3, width=0.086, height=0.086,
                     score=score, rho_depth=score, alpha=0.5, source="depth")


def _review(tmp_path: Path) -> Review:
    proposals = [_proposal("d-1", 1.0, score=0.9), _proposal("d-2", 2.0), _proposal("d-3", 3.0, "switch_1gang")]
    return Review(ReviewStore(tmp_path / "review.sqlite"), proposals, [WALL])


def test_decisions_change_the_state_and_replay_identically(tmp_path: Path) -> None:
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    review.reject("ana", "d-2")
    review.relabel("ben", "d-3", "switch_3gang")
    review.move("ben", "d-3", 3.1, 1.05)
    review.resize("ben", "d-3", 0.09, 0.09)
    added = review.add("ana", "call_point", "W1", 4.0, 1.4, 0.089, 0.093)
    review.delete("ana", "d-2")
    state = {d.id: d for d in review.elements()}
    assert state["d-1"].status == "confirmed" and "d-2" not in state
    assert state["d-3"].type == "switch_3gang" and state["d-3"].center == pytest.approx((3.1, 0.0, 1.05))
    assert state[added.element].status == "confirmed" and state[added.element].type == "call_point"
    again = _review(tmp_path)  # a restarted server: proposals plus the journal
    assert [d.model_dump() for d in again.elements()] == [d.model_dump() for d in review.elements()]
    journal = review.store.decisions()
    assert [d.action for d in journal] == ["confirm", "reject", "relabel", "move", "resize", "add", "delete"]
    assert journal[0].reviewer == "ana" and (journal[0].before or {}).get("status") == "proposed"


def test_undo_and_redo(tmp_path: Path) -> None:
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    review.reject("ana", "d-2")
    review.undo("ana")
    assert review.get("d-2").status == "proposed" and review.get("d-1").status == "confirmed"
    review.undo("ana")
    assert review.get("d-1").status == "proposed"
    with pytest.raises(ReviewError, match="nothing to undo"):
        review.undo("ana")
    review.redo("ana")
    assert review.get("d-1").status == "confirmed"
    assert [d.action for d in review.store.decisions()][-3:] == ["undo", "undo", "redo"]


def test_a_new_decision_clears_redo(tmp_path: Path) -> None:
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    review.undo("ana")
    review.reject("ana", "d-1")
    with pytest.raises(ReviewError, match="nothing to redo"):
        review.redo("ana")
    assert review.get("d-1").status == "rejected"


def test_redo_is_in_the_journal_for_every_process(tmp_path: Path) -> None:
    """A browser on another server (or this one restarted) redoes what this one undid."""
    first = _review(tmp_path)
    first.confirm("ana", "d-1")
    first.relabel("ana", "d-1", "socket_2gang")
    first.undo("ana")
    first.undo("ana")
    second = _review(tmp_path)
    second.redo("ana")
    assert first.get("d-1").status == "confirmed" and first.get("d-1").type == "socket_1gang"
    following = second.next_redo("ana")
    assert following == first.next_redo("ana") and following is not None and following.action == "relabel"
    first.redo("ana")
    assert second.get("d-1").type == "socket_2gang"
    with pytest.raises(ReviewError, match="nothing to redo"):
        second.redo("ana")


def test_one_reviewers_undo_and_redo_leave_the_others_history(tmp_path: Path) -> None:
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    review.undo("ana")
    review.reject("ben", "d-2")
    review.undo("ben")
    review.redo("ana")  # ben's undone reject is above ana's: it must stay redoable
    review.redo("ben")
    assert review.get("d-1").status == "confirmed" and review.get("d-2").status == "rejected"
    review.undo("ana")
    assert review.get("d-2").status == "rejected", "ana's undo takes back ana's decision, not ben's later one"
    assert getattr(review.next_undo("ben"), "action", None) == "reject"


def test_undo_sets_back_only_what_the_decision_changed(tmp_path: Path) -> None:
    """A colleague's later edit survives an undo: the relabel stays, and a reject made after the confirm
    is not taken back by undoing the confirm."""
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    review.relabel("ben", "d-1", "socket_2gang")
    review.undo("ana")
    assert (review.get("d-1").status, review.get("d-1").type) == ("proposed", "socket_2gang")
    review.confirm("ana", "d-3")
    review.reject("ben", "d-3")
    review.undo("ana")
    assert review.get("d-3").status == "rejected"
    added = review.add("ana", "call_point", "W1", 4.0, 1.4, 0.089, 0.093)
    review.delete("ben", added.element)
    review.undo("ana")  # undoing the add of something already deleted: it stays deleted
    assert added.element not in {d.id for d in review.elements()}
    review.undo("ben")  # undoing the delete brings it back
    assert review.get(added.element).type == "call_point"


Operation = Literal["confirm", "reject", "relabel", "move", "delete", "add", "load", "undo", "redo"]
STEPS = st.lists(st.tuples(st.sampled_from(["ana", "ben"]), st.integers(0, 1),
                           st.sampled_from(get_args(Operation)), st.integers(0, 9)), max_size=24)


def _operate(review: Review, reviewer: str, operation: Operation, pick: int) -> Decision | None:
    """One reviewer operation on the `pick`-th element (in id order); None where it does not apply (nothing to
    undo, no element left)."""
    ids = sorted(d.id for d in review.elements()) or ["none"]
    element = ids[pick % len(ids)]
    decision: Decision | None
    try:
        match operation:
            case "confirm":
                decision = review.confirm(reviewer, element)
            case "reject":
                decision = review.reject(reviewer, element)
            case "delete":
                decision = review.delete(reviewer, element)
            case "relabel":
                decision = review.relabel(reviewer, element, f"type_{pick}")
            case "move":
                decision = review.move(reviewer, element, pick / 4, 0.5)
            case "add":
                decision = review.add(reviewer, "call_point", "W1", pick / 3, 1.0, 0.09, 0.09)
            case "load":  # two elements in one transaction: one step to undo
                loaded = review.put_all(reviewer, "load", [_proposal(f"l-{pick}", pick / 2, score=0.5),
                                                           _proposal(f"l-{pick + 1}", pick / 2 + 0.2)])
                decision = loaded[-1] if loaded else None
            case "undo" | "redo" as step:
                decision = review.undo_or_redo(reviewer, step)
            case unexpected:
                assert_never(unexpected)
    except ReviewError:
        return None
    return decision


class _Stacks:
    """The per-reviewer linear history, modelled on its own: the steps (the seqs of one operation's
    decisions) Undo and Redo must take next."""

    def __init__(self) -> None:
        self.done: list[set[int]] = []
        self.undone: list[set[int]] = []

    def took(self, operation: Operation, written: list[Decision]) -> None:
        if operation in ("undo", "redo"):
            source, destination = (self.done, self.undone) if operation == "undo" else (self.undone, self.done)
            assert bool(written) == bool(source), f"{operation} refused exactly when there is none"
            if written:
                assert {d.undoes for d in written} == source[-1], "the whole last step, nothing else"
                destination.append(source.pop())
        elif written:
            self.done.append({d.seq for d in written})
            self.undone.clear()

    def tops(self) -> tuple[int | None, int | None]:
        return (max(self.done[-1]) if self.done else None), (max(self.undone[-1]) if self.undone else None)


def _state(review: Review) -> tuple[list[dict], list[tuple[int | None, int | None]]]:
    """The elements and what each reviewer's Undo and Redo would do next."""
    steps = [(None if d is None else d.seq, None if r is None else r.seq)
             for d, r in ((review.next_undo(who), review.next_redo(who)) for who in ("ana", "ben"))]
    return [d.model_dump() for d in review.elements()], steps


@settings(max_examples=40, deadline=None)
@given(STEPS)
def test_a_fresh_replay_of_the_journal_is_the_live_state(steps: list[tuple[str, int, Operation, int]]) -> None:
    """Two reviewers on two connections (two servers) in any order: a process that only reads the journal
    reaches the same elements and the same undo/redo histories, and one reviewer's undo/redo never moves
    the other's history."""
    with tempfile.TemporaryDirectory() as folder:
        views = [_review(Path(folder)), _review(Path(folder))]
        model = {"ana": _Stacks(), "ben": _Stacks()}
        for reviewer, view, operation, pick in steps:
            other = "ben" if reviewer == "ana" else "ana"
            theirs = (views[view].next_undo(other), views[view].next_redo(other))
            mark = views[view].store.decisions()[-1].seq if views[view].store.decisions() else 0
            _operate(views[view], reviewer, operation, pick)
            model[reviewer].took(operation, views[view].store.decisions(mark))
            if operation in ("undo", "redo"):
                assert (views[view].next_undo(other), views[view].next_redo(other)) == theirs
        fresh = _review(Path(folder))
        assert _state(views[0]) == _state(fresh) == _state(views[1])
        assert _state(fresh)[1] == [model["ana"].tops(), model["ben"].tops()]
        for review in (*views, fresh):
            review.store.close()


@settings(max_examples=30, deadline=None)
@given(STEPS)
def test_undoing_everything_restores_the_proposals_and_redo_brings_it_back(
        steps: list[tuple[str, int, Operation, int]]) -> None:
    """One reviewer alone: undo is the exact inverse of their decisions, redo the exact inverse of undo."""
    with tempfile.TemporaryDirectory() as folder:
        review = _review(Path(folder))
        start = _state(review)[0]
        for _, _, operation, pick in steps:
            _operate(review, "ana", operation, pick)
        reached, undone = _state(review), 0
        while review.next_undo("ana") is not None:
            review.undo("ana")
            undone += 1
        assert _state(review)[0] == start
        for _ in range(undone):
            review.redo("ana")
        assert _state(review) == reached, "the same elements, and Undo / Redo would do the same next"
        review.store.close()


def _add_many(review: Review, count: int, ids: list[str]) -> None:
    for k in range(count):
        ids.append(review.add("ana", "call_point", "W1", k / count, 1.0, 0.09, 0.09).element)


def test_two_threads_never_give_two_elements_one_id(tmp_path: Path) -> None:
    views = [_review(tmp_path), _review(tmp_path)]
    ids: list[str] = []
    threads = [threading.Thread(target=_add_many, args=(view, 60, ids)) for view in views]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(ids) == len(set(ids)) == 120
    assert len([d for d in _review(tmp_path).elements() if d.id.startswith("m-")]) == 120


def test_two_processes_never_give_two_elements_one_id(tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
        from pathlib import Path
        from tests.app.test_review import _add_many, _review
        ids = []
        _add_many(_review(Path({str(tmp_path)!r})), 60, ids)
        print(" ".join(ids))
    """)
    writers = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
               for _ in range(2)]
    ids = [ident for writer in writers for ident in writer.communicate(timeout=120)[0].split()]
    assert [writer.returncode for writer in writers] == [0, 0]
    assert len(ids) == len(set(ids)) == 120
    assert len([d for d in _review(tmp_path).elements() if d.id.startswith("m-")]) == 120


def test_a_step_of_many_decisions_is_undone_and_redone_whole(tmp_path: Path) -> None:
    """Opening a truth file replaces every element in one transaction; one Undo takes all of it back."""
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    start = [d.model_dump() for d in review.elements()]
    loaded = review.put_all("ana", "load", [_proposal("t-1", 0.5), _proposal("d-1", 1.2)], replace=True)
    assert len(loaded) == 4 and len({d.batch for d in loaded}) == 1
    reached = [d.model_dump() for d in review.elements()]
    review.undo("ana")
    assert [d.model_dump() for d in review.elements()] == start
    assert [d.action for d in review.store.decisions()[-4:]] == ["undo"] * 4
    review.redo("ana")
    assert [d.model_dump() for d in review.elements()] == reached
    review.undo("ana")
    review.undo("ana")  # then the confirm before it
    assert review.get("d-1").status == "proposed" and len(review.elements()) == 3


def test_two_browsers_see_each_other_and_the_later_edit_wins(tmp_path: Path) -> None:
    first, second = _review(tmp_path), _review(tmp_path)
    first.confirm("ana", "d-1")
    assert second.get("d-1").status == "confirmed"
    second.reject("ben", "d-1")
    first.relabel("ana", "d-1", "socket_2gang")
    element = second.get("d-1")
    assert element.type == "socket_2gang"  # the later decision applied to what it saw
    assert [(d.reviewer, d.action) for d in first.store.decisions()] == [("ana", "confirm"), ("ben", "reject"),
                                                                         ("ana", "relabel")]


def test_a_reviewer_name_is_required(tmp_path: Path) -> None:
    with pytest.raises(ReviewError, match="reviewer name"):
        _review(tmp_path).confirm("  ", "d-1")


def test_re_proposals_keep_decisions(tmp_path: Path) -> None:
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    review.reject("ana", "d-2")
    rerun = [_proposal("d-9", 1.02), _proposal("d-8", 2.03), _proposal("d-7", 4.5)]
    merged = {d.id: d for d in merge_proposals(review.elements(), rerun, {"W1": WALL})}
    assert set(merged) == {"d-1", "d-2", "d-7"}
    assert merged["d-1"].status == "confirmed" and merged["d-2"].status == "rejected"


def test_kill_9_loses_no_stored_decision(tmp_path: Path) -> None:
    """A server process killed mid-session: every decision it reported as stored is in the journal."""
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
        from pathlib import Path
        from app.store import Decision, ReviewStore
        store = ReviewStore(Path({str(tmp_path / "review.sqlite")!r}))
        k = 0
        while True:
            k += 1
            decision = store.record("ana", "detection", f"d-{{k % 7}}", "confirm", {{"k": k - 1}}, {{"k": k}})
            print(decision.seq, flush=True)
    """)
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    reported: list[int] = []
    deadline = time.monotonic() + 20
    while len(reported) < 200 and time.monotonic() < deadline:
        line = process.stdout.readline() if process.stdout else ""
        if line:
            reported.append(int(line))
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert len(reported) >= 200
    stored = {d.seq for d in ReviewStore(tmp_path / "review.sqlite").decisions()}
    assert set(reported) <= stored


def test_kill_9_during_many_element_writes_leaves_whole_steps(tmp_path: Path) -> None:
    """A process writing 40-element steps (a truth file each) killed at any moment: every step in the journal
    is whole, so a replay never shows half a truth file."""
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
        from pathlib import Path
        from tests.app.test_review import _proposal, _review
        review = _review(Path({str(tmp_path)!r}))
        k = 0
        while True:
            k += 1
            review.put_all("ana", "load", [_proposal(f"t-{{i}}", i / 10 + k % 2) for i in range(40)])
            print(k, flush=True)
    """)
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    reported = 0
    deadline = time.monotonic() + 20
    while reported < 15 and time.monotonic() < deadline:
        reported += bool(process.stdout and process.stdout.readline())
    time.sleep(0.013)  # somewhere inside a later transaction
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    steps: dict[int | None, int] = {}
    for decision in ReviewStore(tmp_path / "review.sqlite").decisions():
        steps[decision.batch] = steps.get(decision.batch, 0) + 1
    assert len(steps) >= reported >= 15 and set(steps.values()) == {40}


def test_review_export_writes_the_reviewed_detections(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    import numpy as np

    from app.cli import main
    from pipeline.io.ply import write_ply
    from pipeline.models import DetectionsFile
    from pipeline.project import create_project

    write_ply(tmp_path / "s.ply", np.random.default_rng(0).uniform(0, 1, (50, 3)).astype(np.float32))
    project, _ = create_project(tmp_path / "p", [tmp_path / "s.ply"])
    proposals = [_proposal("d-1", 1.0), _proposal("d-2", 2.0), _proposal("d-3", 3.0)]
    (project.folder / "detections.json").write_text(DetectionsFile(walls=[WALL], detections=proposals)
                                                    .model_dump_json())
    review = Review(ReviewStore(project.folder / "review.sqlite"), proposals, [WALL])
    review.confirm("ana", "d-1")
    review.reject("ana", "d-3")
    assert main(["review", "export", str(project.folder), "--out", str(tmp_path / "reviewed.json")]) == 0
    exported = json.loads((tmp_path / "reviewed.json").read_text())["detections"]
    assert {(d["id"], d["status"]) for d in exported} == {("d-1", "confirmed"), ("d-3", "rejected")}
    import ifcopenshell

    assert main(["export", str(project.folder), "--ifc", str(tmp_path / "confirmed.ifc")]) == 0
    assert len(ifcopenshell.open(str(tmp_path / "confirmed.ifc")).by_type("IfcOutlet")) == 1, "the journal counts"


def test_many_elements_are_stored_in_one_transaction_or_none(tmp_path: Path) -> None:
    review = _review(tmp_path)
    replaced = [_proposal("t-1", 0.5), _proposal("d-1", 1.2)]
    decisions = review.put_all("ana", "load", replaced, replace=True)
    assert sorted((d.element, d.action) for d in decisions) == [("d-1", "load"), ("d-2", "delete"),
                                                                 ("d-3", "delete"), ("t-1", "load")]
    assert len({d.at for d in decisions}) == 1
    assert sorted(d.id for d in review.elements()) == ["d-1", "t-1"]
    assert review.put_all("ana", "load", replaced, replace=True) == [], "loading the same again changes nothing"
    with pytest.raises(TypeError):  # a value the journal cannot store: the whole batch is rolled back
        review.store.record_all("ana", "detection", [("x", "add", None, {"ok": 1}, None),
                                                     ("y", "add", None, {"bad": object()}, None)])
    assert len(review.store.decisions()) == len(decisions)


def test_a_rebase_onto_new_walls_moves_and_adds_in_the_new_frames(tmp_path: Path) -> None:
    """A run after a new scan may find the walls elsewhere and under other ids: the review's frames follow,
    so a move's stored centre is where (u, v) is on the new wall and an add on a new wall id is stored."""
    review = _review(tmp_path)
    review.confirm("ana", "d-1")
    shifted = WALL | {"origin": [10.0, 0.0, 0.0]}
    extra = WALL | {"id": "W2", "origin": [0.0, 5.0, 0.0]}
    review.rebase(review.proposals(), [shifted, extra])
    moved = review.move("ana", "d-1", 0.5, 1.0)
    assert moved.after is not None and moved.after["center"] == pytest.approx([10.5, 0.0, 1.0])
    added = review.add("ana", "call_point", "W2", 1.0, 1.5, 0.09, 0.09)
    assert review.get(added.element).center == pytest.approx((1.0, 5.0, 1.5))
    review.rebase([_proposal("d-9", 4.0)], [WALL], keep_decided=False)
    assert {d.id for d in review.proposals()} == {"d-9"}, "the proposals replace the old ones as they are"


def test_review_export_reads_the_journal_without_creating_or_changing_it(tmp_path: Path) -> None:
    import numpy as np

    from app.cli import main
    from pipeline.io.ply import write_ply
    from pipeline.models import DetectionsFile
    from pipeline.project import create_project

    write_ply(tmp_path / "s.ply", np.random.default_rng(0).uniform(0, 1, (50, 3)).astype(np.float32))
    project, _ = create_project(tmp_path / "p", [tmp_path / "s.ply"])
    (project.folder / "detections.json").write_text(DetectionsFile(walls=[WALL], detections=[_proposal("d-1", 1.0)])
                                                    .model_dump_json())
    journal = project.folder / "review.sqlite"
    assert main(["review", "export", str(project.folder), "--out", str(tmp_path / "none.json")]) == 0
    assert not journal.exists(), "exporting must not create a journal"
    store = ReviewStore(journal)
    Review(store, [_proposal("d-1", 1.0)], [WALL]).confirm("ana", "d-1")
    store.close()
    before = {p.name: p.read_bytes() for p in project.folder.glob("review.sqlite*")}
    assert main(["review", "export", str(project.folder), "--out", str(tmp_path / "one.json")]) == 0
    assert main(["export", str(project.folder), "--ifc", str(tmp_path / "one.ifc")]) == 0
    assert {p.name: p.read_bytes() for p in project.folder.glob("review.sqlite*")} == before
