"""Free-standing objects in the review: queued with wall components, decided like them, drawn as boxes."""

from __future__ import annotations

from pathlib import Path

import ifcopenshell
import ifcopenshell.geom
import numpy as np
import pytest
from pxr import Usd, UsdGeom

from app.camera import facing_box
from app.queue import QueueFilter, place, queue
from app.review import Review, ReviewError, merge_proposals
from app.scene import BoxOutline, box_corners, box_segments, rotation_yaw, yaw_rotation
from app.store import ReviewStore
from pipeline.models import Detection, OrientedBox
from tests.app.test_review import WALL, _proposal

BOX = OrientedBox(center=(2.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=90.0)


def _standing(ident: str = "d-free", score: float = 0.8) -> Detection:
    return Detection(id=ident, type="cabinet", wall=None, center=BOX.center, u=0.0, v=0.0, width=0.5, height=0.9,
                     score=score, alpha=0.0, source="depth", box=BOX)


def test_free_standing_objects_are_queued_and_decided_like_wall_components(tmp_path: Path) -> None:
    review = Review(ReviewStore(tmp_path / "review.sqlite"), [_proposal("d-1", 1.0), _standing()], [WALL])
    assert [d.id for d in queue(review.elements(), QueueFilter())] == ["d-1", "d-free"]  # equal margins: by place
    assert place(review.get("d-free")) == "floor"
    review.relabel("ana", "d-free", "shelf")
    review.confirm("ana", "d-free")
    decided = review.get("d-free")
    assert (decided.type, decided.status, decided.box) == ("shelf", "confirmed", BOX)
    with pytest.raises(ReviewError, match="stands on the floor"):
        review.move("ana", "d-free", 1.0, 1.0)
    again = merge_proposals(review.elements(), [_standing("d-new", 0.7)], {"W1": WALL})
    assert [d.id for d in again if d.wall is None] == ["d-free"], "re-found where it was: the decision stays"


def test_a_box_is_drawn_as_its_twelve_edges_at_its_corners() -> None:
    corners = box_corners(BOX)
    np.testing.assert_allclose(corners.mean(axis=0), BOX.center)
    np.testing.assert_allclose(np.ptp(corners, axis=0), [0.4, 0.5, 0.9], atol=1e-9)  # turned by 90°
    segments, colours = box_segments([BoxOutline(BOX, (255, 0, 0))], np.array([2.0, 1.0, 0.0]))
    assert segments.shape == (12, 2, 3) and colours.shape == (12, 2, 3)
    lengths = sorted(np.round(np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1), 6))
    assert lengths == [0.4] * 4 + [0.5] * 4 + [0.9] * 4


def test_the_camera_faces_a_free_standing_object_from_the_room() -> None:
    # turned by 180°, the box's y (toward the wall behind it) is −Y: the room, and the camera, are toward +Y
    turned = OrientedBox(center=(2.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=180.0)
    position, look_at = facing_box(turned, np.zeros(3))
    np.testing.assert_allclose(look_at, turned.center)
    assert position[1] > turned.center[1] + 1.5 and position[2] > turned.center[2]


def test_a_corrected_box_is_journalled_and_replayed_on_reopen(tmp_path: Path) -> None:
    store = ReviewStore(tmp_path / "review.sqlite")
    review = Review(store, [_standing()], [WALL])
    moved = review.edit_box("ana", "d-free", 2.1, 0.95, 80.0, (0.5, 0.4, 0.9))
    resized = review.edit_box("ana", "d-free", 2.1, 0.95, 80.0, (0.6, 0.45, 1.2))
    assert (moved.action, resized.action) == ("move", "resize"), "a turn is a move, new sides a resize"
    store.close()
    again = Review(ReviewStore(tmp_path / "review.sqlite"), [_standing()], [WALL])
    reopened = again.get("d-free")
    assert reopened.box == OrientedBox(center=(2.1, 0.95, 0.6), size=(0.6, 0.45, 1.2), yaw_deg=80.0), \
        "it stands where it stood: the bottom stays at 0"
    assert (reopened.center, reopened.width, reopened.height) == ((2.1, 0.95, 0.6), 0.6, 1.2)
    with pytest.raises(ReviewError, match="hangs on a wall"):
        Review(ReviewStore(tmp_path / "other.sqlite"), [_proposal("d-1", 1.0)], [WALL]).edit_box(
            "ana", "d-1", 1.0, 1.0, 0.0, (0.1, 0.1, 0.1))
    with pytest.raises(ReviewError, match="correct its box"):
        again.resize("ana", "d-free", 0.5, 0.5)


def test_a_handle_turned_about_z_gives_its_yaw_back() -> None:
    for yaw in (-179.0, -30.0, 0.0, 45.5, 180.0):
        assert rotation_yaw(yaw_rotation(yaw)) == pytest.approx(yaw)


def test_the_corrected_box_is_what_ifc_and_usd_export(tmp_path: Path) -> None:
    from pipeline.bim.ifc import build_ifc, write_ifc
    from pipeline.bim.usd import write_usd
    from tests.pipeline.bim.test_freestanding_export import _cabinet, _library
    from tests.pipeline.bim.test_ifc import _building_walls

    store = ReviewStore(tmp_path / "review.sqlite")
    Review(store, [_cabinet()], [WALL]).edit_box("ana", "d-free", 2.5, 1.5, -20.0, (0.8, 0.3, 1.5))
    confirmed = Review(store, [_cabinet()], [WALL]).elements()  # replayed from the journal
    library = _library(tmp_path / "lib")
    path = tmp_path / "free.ifc"
    write_ifc(path, build_ifc(_building_walls(), confirmed, library))
    model = ifcopenshell.open(str(path))
    (element,) = model.by_type("IfcFurniture")
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    vertices = np.asarray(ifcopenshell.geom.create_shape(settings, element).geometry.verts).reshape(-1, 3)
    np.testing.assert_allclose(vertices.mean(axis=0), (2.5, 1.5, 0.75), atol=1e-3)
    turn = np.radians(-20.0)
    along = (vertices[:, :2] - (2.5, 1.5)) @ np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    np.testing.assert_allclose(np.ptp(along, axis=0), (0.8, 0.3), atol=1e-3)
    usd = tmp_path / "free.usda"
    write_usd(usd, _building_walls(), confirmed, library, project_name="p")
    stage = Usd.Stage.Open(str(usd))
    prim = stage.GetPrimAtPath("/World/Elements/d_free")
    bound = UsdGeom.BBoxCache(Usd.TimeCode.Default(), ["default"]).ComputeWorldBound(prim).ComputeAlignedRange()
    np.testing.assert_allclose(np.array(bound.GetMidpoint()), (2.5, 1.5, 0.75), atol=1e-4)
    assert bound.GetSize()[2] == pytest.approx(1.5, abs=1e-4)


def test_box_values_from_the_browser_are_checked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from types import SimpleNamespace

    from app.project_session import ProjectSession
    from pipeline import stages
    from pipeline.errors import AsisError
    from pipeline.models import DetectParams
    from pipeline.progress import Progress
    from tests.app.conftest import tiny_project
    from tests.app.test_project_session import _fake_run

    wall = {"id": "W1", "origin": [0.0, 0.0, 0.0], "u": [1.0, 0.0, 0.0], "v": [0.0, 0.0, 1.0],
            "normal": [0.0, 1.0, 0.0], "width": 4.0, "height": 2.5}
    side = wall | {"id": "W2", "origin": [0.0, 3.0, 0.0], "u": [0.0, -1.0, 0.0], "normal": [1.0, 0.0, 0.0],
                   "width": 3.0}
    _fake_run(monkeypatch, [wall, side])  # a room's corner: boxes may stand in x 0…4, y 0…3 (and 0.5 m past)
    run = stages.detect()
    monkeypatch.setattr(stages, "detect", lambda *_, **__: SimpleNamespace(
        detections=[_standing()], walls=run.walls, finishes={}, stage_seconds={}, warnings=[], document=run.document))
    session = ProjectSession(tiny_project(tmp_path))
    try:
        session.run_pipeline(DetectParams(), Progress())
        for centre, yaw, size, message in (
                ((float("nan"), 1.0), 0.0, (0.5, 0.4, 0.9), "x .m.: nan is not a number"),
                ((2.0, 1.0), float("inf"), (0.5, 0.4, 0.9), "yaw .°.: inf is not a number"),
                ((2.0, 1.0), 400.0, (0.5, 0.4, 0.9), "outside -360…360"),
                ((9.0, 1.0), 0.0, (0.5, 0.4, 0.9), "x .m.: 9 is outside -0.5…4.5"),
                ((2.0, 1.0), 0.0, (0.5, 0.0, 0.9), "box y .m.: 0 is outside"),
                ((2.0, 1.0), 0.0, (0.5, 0.4, 12.0), "box z .m.: 12 is outside"),
                ((2.0, 1.0), 0.0, (0.5, "0.4", 0.9), "'0.4' is not a number"),
                ((2.0, 1.0), 0.0, (0.5, 0.4), "not a box size"),
                ("2, 1", 0.0, (0.5, 0.4, 0.9), "not a point in plan")):
            with pytest.raises(AsisError, match=message):
                session.edit_box("detection", "ana", "d-free", centre, yaw, size)
        assert session.store.decisions() == [], "nothing refused is stored"
        decision = session.edit_box("detection", "ana", "d-free", np.array([2.2, 1.1]), np.float64(270.0),
                                    [0.5, 0.4, 0.9])
        assert decision.after is not None and decision.after["box"]["yaw_deg"] == -90.0, "kept in (−180, 180]"
    finally:
        session.close()


def test_the_panel_moves_and_turns_a_box_by_its_handle_and_resizes_it_by_its_fields(tmp_path: Path) -> None:
    from unittest.mock import MagicMock

    from app.panels.review import ReviewPanel
    from app.project_session import ProjectSession
    from app.session import Session
    from tests.app.conftest import tiny_project
    from tests.app.test_panels import _FakeGui

    session = ProjectSession(tiny_project(tmp_path))
    walls = [WALL, WALL | {"id": "W2", "origin": [0.0, 3.0, 0.0], "u": [0.0, -1.0, 0.0], "width": 3.0}]
    session.walls = {w["id"]: w for w in walls}
    session.review = Review(session.store, [_standing()], walls)
    client = MagicMock()
    client.gui = _FakeGui()
    try:
        panel = ReviewPanel(Session(client, reviewer="ana"), "Review", session, "detection", lambda _: None,
                            np.array([1.0, 0.0, 0.0]))
        panel.refresh()
        box_handle = client.scene.add_transform_controls.return_value.on_update.call_args_list[0].args[0]
        box_handle(MagicMock(phase="end", target=MagicMock(position=(1.2, 1.1, 0.45), wxyz=yaw_rotation(30.0))))
        moved = session.review.get("d-free").box
        assert moved is not None and moved.center[:2] == pytest.approx((2.2, 1.1)) and moved.yaw_deg == 30.0
        box_handle(MagicMock(phase="end", target=MagicMock(position=(float("nan"), 1.1, 0.45), wxyz=(1, 0, 0, 0))))
        title, body = client.add_notification.call_args.args
        assert title == "Not stored" and "not a number" in body
        panel.refresh()
        panel.box_fields.sides[2].value = 1200.0
        client.gui.clicks["Apply box"](None)
        resized = session.review.get("d-free").box
        assert resized is not None and resized.size == (0.5, 0.4, 1.2) and resized.center == (2.2, 1.1, 0.6)
    finally:
        session.close()
