"""Review logic without a browser: journal replay, undo/redo, two reviewers, re-proposals, kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from app.review import Review, ReviewError, merge_proposals
from app.store import ReviewStore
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
    assert journal[0].reviewer == "ana" and journal[0].before["status"] == "proposed"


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
        from app.store import ReviewStore
        store = ReviewStore(Path({str(tmp_path / "review.sqlite")!r}))
        k = 0
        while True:
            k += 1
            decision = store.record("ana", "detection", f"d-{{k % 7}}", "confirm", {{"k": k - 1}}, {{"k": k}})
            print(decision.seq, flush=True)
    """)
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    reported = []
    deadline = time.monotonic() + 20
    while len(reported) < 200 and time.monotonic() < deadline:
        line = process.stdout.readline()
        if line:
            reported.append(int(line))
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert len(reported) >= 200
    stored = {d.seq for d in ReviewStore(tmp_path / "review.sqlite").decisions()}
    assert set(reported) <= stored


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
