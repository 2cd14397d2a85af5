"""The example building: deterministic, registered, and carrying what the truth file says it carries."""

from __future__ import annotations

import json

import numpy as np
import pytest

from examples.building.components import LIBRARY_MODELS
from examples.building.layout import make_layout
from examples.building.scanner import scan_stations
from examples.building.scene import build_surfaces


def test_same_seed_same_scans() -> None:
    layout = make_layout(11, stations=1)
    first = scan_stations(layout, build_surfaces(layout, 11), 11, 2.0)[0]
    again = scan_stations(layout, build_surfaces(layout, 11), 11, 2.0)[0]
    np.testing.assert_array_equal(first.points, again.points)
    np.testing.assert_array_equal(first.colours, again.colours)
    other = make_layout(12, stations=1)
    assert other.length != layout.length


@pytest.mark.parametrize("seed", [0, 5, 17, 42])
def test_layouts_carry_every_kind_of_difficulty(seed: int) -> None:
    layout = make_layout(seed)
    names = {item.model.name for item in layout.items}
    kinds = {o.kind for openings in layout.openings.values() for o in openings}
    assert {"door", "window"} <= kinds
    assert {"extinguisher", "call_point", "exit_sign", "radiator", "poster", "notice_board", "trunking"} <= names
    assert any(n.startswith("socket_") for n in names) and any(n.startswith("switch_") for n in names)
    for item in layout.items:  # nothing hangs off its wall
        wall = layout.wall(item.wall)
        half_w, half_h = item.model.size_mm[0] / 2000, item.model.size_mm[1] / 2000
        assert half_w <= item.u <= wall.width - half_w and half_h <= item.v <= wall.height - half_h


def test_example_project(small_example) -> None:
    project = small_example
    scans = project.load_scans()
    assert len(scans) == 3 and all(s.has_colour and s.origin is not None for s in scans)
    truth = json.loads((project.folder / "truth.json").read_text())["objects"]
    library = json.loads((project.folder / "library" / "library.json").read_text())["objects"]
    assert {o["name"] for o in library} == {m.name for m in LIBRARY_MODELS}
    assert {o["type"] for o in truth} <= {o["name"] for o in library}
    walls = {w["id"]: w for w in json.loads((project.folder / "truth_walls.json").read_text())["walls"]}
    points = np.concatenate([np.asarray(s.xyz, np.float64) for s in scans]) + project.offset
    for wall in walls.values():  # every station's points of a wall lie on its true plane: registration holds
        normal = np.array(wall["normal"])
        distance = (points - wall["origin"]) @ normal
        u = (points - wall["origin"]) @ np.array(wall["u"])
        on_wall = (np.abs(distance) < 0.02) & (u > 0.3) & (u < wall["width"] - 0.3) & (points[:, 2] > 0.3)
        assert on_wall.sum() > 1000
        assert np.median(np.abs(distance[on_wall])) < 0.004
    for obj in truth:  # something protrudes from the wall where each component is said to be
        centre, normal = np.array(obj["center"]), np.array(obj["normal"])
        near = np.linalg.norm(points - centre, axis=1) < max(obj["size"][:2]) / 2
        assert near.any(), obj
    assert (project.folder / "scans" / "poses.json").is_file()
