"""The wall frame: orthonormal, right-handed, and `to_wall` undoes `to_world` whatever the wall."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.geometry import WallFrame, in_plane_distance
from pipeline.models import WallRecord

_coordinate = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
_angle = st.floats(0.0, 2 * np.pi, allow_nan=False)


@st.composite
def frames(draw) -> WallFrame:
    yaw = draw(_angle)
    origin = np.array([draw(_coordinate), draw(_coordinate), draw(_coordinate)])
    return WallFrame.vertical(origin, np.array([np.cos(yaw), np.sin(yaw), 0.0]))


@given(frames())
def test_the_frame_is_orthonormal_and_right_handed(frame: WallFrame) -> None:
    np.testing.assert_allclose(frame.rotation.T @ frame.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(frame.u, frame.v), frame.normal, atol=1e-12)
    np.testing.assert_array_equal(frame.v, [0.0, 0.0, 1.0])


@given(frames(), arrays(float, (7, 3), elements=_coordinate))
def test_to_wall_undoes_to_world(frame: WallFrame, wall_points: np.ndarray) -> None:
    s, t, depth = wall_points.T
    world = frame.to_world(s, t, depth)
    assert world.shape == (7, 3)
    for found, planted in zip(frame.to_wall(world), (s, t, depth), strict=True):
        np.testing.assert_allclose(found, planted, atol=1e-9)
    np.testing.assert_allclose(frame.depth_of(world), depth, atol=1e-9)


@given(frames(), arrays(float, (5, 3), elements=_coordinate))
def test_to_world_undoes_to_wall(frame: WallFrame, world: np.ndarray) -> None:
    np.testing.assert_allclose(frame.to_world(*frame.to_wall(world)), world, atol=1e-9)


def test_to_world_broadcasts_to_a_grid_and_keeps_units() -> None:
    frame = WallFrame.vertical(np.array([10.0, 20.0, 0.5]), np.array([0.0, -1.0, 0.0]))
    grid = frame.to_world(np.array([0.0, 1.0, 2.0])[None, :], np.array([0.0, 0.5])[:, None])
    assert grid.shape == (2, 3, 3)
    np.testing.assert_allclose(grid[1, 2], [10.0 + 2.0, 20.0, 1.0])  # u = Z × (0, −1, 0) = (1, 0, 0)
    np.testing.assert_allclose(frame.to_world(0.0, 0.0, 0.25), [10.0, 19.75, 0.5])


def test_float32_clouds_stay_float32_and_local_frames_follow_the_offset() -> None:
    record = WallRecord(id="W1", origin=(1000.0, 2000.0, 0.0), u=(0.0, 1.0, 0.0), normal=(-1.0, 0.0, 0.0),
                        width=4.0, height=2.5)
    world = WallFrame.from_wall(record)
    local = world.translated(-np.array([1000.0, 2000.0, 0.0]))
    points = np.array([[-0.1, 1.5, 2.0]], np.float32)
    s, t, depth = local.to_wall(points)
    assert s.dtype == t.dtype == depth.dtype == np.float32
    np.testing.assert_allclose([s[0], t[0], depth[0]], [1.5, 2.0, 0.1], atol=1e-6)
    np.testing.assert_allclose(world.to_world(1.5, 2.0, 0.1), [999.9, 2001.5, 2.0])


def test_from_wall_reads_the_detections_file_record() -> None:
    record = {"id": "W2", "origin": [1.0, 2.0, 3.0], "u": [1.0, 0.0, 0.0], "v": [0.0, 0.0, 1.0],
              "normal": [0.0, -1.0, 0.0], "width": 3.0, "height": 2.7}
    frame = WallFrame.from_wall(record)
    np.testing.assert_array_equal(frame.origin, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(frame.rotation, np.column_stack([record["u"], record["v"], record["normal"]]))
    without_v = WallFrame.from_wall({k: v for k, v in record.items() if k != "v"})
    np.testing.assert_array_equal(without_v.v, [0.0, 0.0, 1.0])
    assert not frame.origin.flags.writeable


def test_offsets_along_the_face() -> None:
    frame = WallFrame.vertical(np.zeros(3), np.array([0.0, -1.0, 0.0]))
    ds, dt, ddepth = frame.to_wall_offset(np.array([0.3, -0.2, 0.1]))
    assert (float(ds), float(dt), float(ddepth)) == (0.3, 0.1, 0.2)
    wall = {"normal": [0.0, -1.0, 0.0]}
    assert in_plane_distance(np.array([0.3, -0.2, 0.4]), np.zeros(3), wall) == 0.5


def test_integer_input_gives_float_frames_and_coordinates() -> None:
    frame = WallFrame.from_wall({"origin": [[1], [2], [3]], "u": [1, 0, 0], "normal": [0, -1, 0]})
    assert frame.origin.shape == (3,) and frame.origin.dtype == frame.u.dtype == np.float64
    half = WallFrame.vertical(np.array([0.5, 0.5, 0.5]), np.array([0, -1, 0]))
    s, t, depth = half.to_wall(np.array([[1, 0, 1]]))  # integer points, fractional origin
    np.testing.assert_allclose([s[0], t[0], depth[0]], [0.5, 0.5, 0.5])
    assert half.depth_of(np.array([[1, 0, 1]])).dtype == np.float64
    assert half.depth_of(np.array([[1, 0, 1]], np.float32)).dtype == np.float32


@given(frames(), arrays(np.float32, (50, 3), elements=st.floats(-100, 100, width=32)))
def test_to_plane_is_to_wall_without_the_depth(frame: WallFrame, points: np.ndarray) -> None:
    """`pipeline.ortho` takes s, t from `to_plane`: the very numbers `to_wall` gives, float32 in, float32 out."""
    s, t = frame.to_plane(points)
    wall_s, wall_t, _ = frame.to_wall(points)
    assert s.dtype == np.float32 and np.array_equal(s, wall_s) and np.array_equal(t, wall_t)
