"""Free-standing objects in the review: queued with wall components, decided like them, drawn as boxes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.camera import facing_box
from app.queue import QueueFilter, place, queue
from app.review import Review, ReviewError, merge_proposals
from app.scene import BoxOutline, box_corners, box_segments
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
