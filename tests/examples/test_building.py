"""The example building: deterministic, registered, and carrying what the truth file says it carries."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from examples.building.components import LIBRARY_MODELS
from examples.building.layout import make_layout
from examples.building.scanner import station_scans
from examples.building.scene import build_surfaces, component
from examples.building.standing import standing_kinds
from examples.building.write import truth_objects, truth_walls
from pipeline.geometry import WallFrame
from pipeline.models import UNKNOWN

_EXAMPLE_SEED = 3
"""The seed of the session's `small_example` (tests/conftest.py)."""


def _generated_truth(project) -> list[dict]:
    """The example's components as the generator places them (the project's `truth.json` is shared with tests
    that review and edit it); the walls file, which nothing edits, proves the layout is seed 3's."""
    layout = make_layout(_EXAMPLE_SEED)
    assert json.loads((project.folder / "truth_walls.json").read_text()) == truth_walls(layout, np.zeros(3))
    return _components(truth_objects(layout, np.zeros(3)))


def _components(truth: dict) -> list[dict]:
    """The wall components of a truth file (free-standing objects have a box and no wall)."""
    return [obj for obj in truth["objects"] if obj.get("box") is None]


def _protrusion_mm(points: np.ndarray, obj: dict) -> float:
    """Median height of the points over the middle of the component's footprint above those of a 10 cm ring
    of wall around it, along the component's normal (NaN where the scans did not see it)."""
    frame = WallFrame.vertical(np.array(obj["center"]), np.array(obj["normal"]))
    s, t, depth = frame.to_wall(points)
    half_w, half_h, deep = obj["size"][0] / 2, obj["size"][1] / 2, obj["size"][2]
    across, up = np.abs(s), np.abs(t)
    near = np.abs(depth) < deep + 0.05
    middle = near & (across < 0.5 * half_w) & (up < 0.5 * half_h)
    ring = near & (across < half_w + 0.1) & (up < half_h + 0.1) & ((across > half_w + 0.03) | (up > half_h + 0.03))
    if middle.sum() < 10 or ring.sum() < 10:
        return float("nan")
    return float(np.median(depth[middle]) - np.median(depth[ring])) * 1000


def _protrudes_as_it_should(measured_mm: float, obj: dict) -> bool:
    """Sockets' plates bevel (~half their depth at the median), switches' rockers stand a little proud."""
    deep_mm = obj["size"][2] * 1000
    return max(1.0, 0.3 * deep_mm) <= measured_mm <= 1.5 * deep_mm + 1.0


def test_same_seed_same_scans() -> None:
    layout = make_layout(11, stations=1)
    first = next(station_scans(layout, build_surfaces(layout, 11), 11, 2.0))
    again = next(station_scans(layout, build_surfaces(layout, 11), 11, 2.0))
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
    assert {o["name"] for o in library if not o.get("free_standing")} == {m.name for m in LIBRARY_MODELS}
    assert {o["name"] for o in library if o.get("free_standing")} == {kind[0] for kind in standing_kinds()}
    assert {o["type"] for o in truth} <= {o["name"] for o in library} | {UNKNOWN}
    walls = {w["id"]: w for w in json.loads((project.folder / "truth_walls.json").read_text())["walls"]}
    points = np.concatenate([np.asarray(s.xyz, np.float64) for s in scans]) + project.offset
    for wall in walls.values():  # every station's points of a wall lie on its true plane: registration holds
        normal = np.array(wall["normal"])
        distance = (points - wall["origin"]) @ normal
        u = (points - wall["origin"]) @ np.array(wall["u"])
        on_wall = (np.abs(distance) < 0.02) & (u > 0.3) & (u < wall["width"] - 0.3) & (points[:, 2] > 0.3)
        assert on_wall.sum() > 1000
        assert np.median(np.abs(distance[on_wall])) < 0.004
    for obj in _generated_truth(project):  # each component stands proud of its wall by about its depth
        measured_mm = _protrusion_mm(points, obj)
        assert _protrudes_as_it_should(measured_mm, obj), (obj["type"], obj["center"], measured_mm)
    assert (project.folder / "scans" / "poses.json").is_file()


def test_the_protrusion_measure_fails_where_the_component_is_absent() -> None:
    """The check above can fail: the same corridor scanned without its components measures ~0 at each."""
    layout = make_layout(_EXAMPLE_SEED, stations=1)
    bare = dataclasses.replace(layout, items=[i for i in layout.items if not i.model.in_library])
    truth = [o for o in _components(truth_objects(layout, np.zeros(3))) if o["type"] != UNKNOWN]  # bare keeps them
    measured = {}
    for name, scanned in (("with", layout), ("without", bare)):
        scan = next(station_scans(scanned, build_surfaces(scanned, _EXAMPLE_SEED), _EXAMPLE_SEED, 0.3))
        points = scan.points.astype(float) @ scan.pose[:3, :3].T + scan.pose[:3, 3]
        measured[name] = [_protrusion_mm(points, obj) for obj in truth]
    seen = [k for k, value in enumerate(measured["with"]) if np.isfinite(value)]
    assert len(seen) >= 5
    assert all(_protrudes_as_it_should(measured["with"][k], truth[k]) for k in seen), measured["with"]
    assert not any(_protrudes_as_it_should(measured["without"][k], truth[k]) for k in seen), measured["without"]


def test_the_truth_lists_protruding_distractors_as_unknown_boxes_after_the_components() -> None:
    layout = make_layout(_EXAMPLE_SEED)
    truth = _components(truth_objects(layout, np.zeros(3)))  # free-standing objects come last, apart
    components = [i for i in layout.items if i.model.in_library]
    assert [o["type"] for o in truth[: len(components)]] == [i.model.name for i in components]  # ids as before
    unknown = truth[len(components):]
    assert {o["type"] for o in unknown} == {UNKNOWN}
    expected = sorted(tuple(round(s, 3) for s in i.model.size_mm) for i in layout.items
                      if not i.model.in_library and i.model.name != "poster")
    assert sorted(tuple(round(s * 1000, 3) for s in o["size"]) for o in unknown) == expected


@pytest.mark.parametrize("seed", [0, 1, 2, 4, 7])
def test_a_junction_box_hangs_askew_and_is_drawn_turned(seed: int) -> None:
    """One unknown per corridor turned 10–30° in its wall plane, listed last with its turn; its mesh is the
    model's footprint turned about its centre (raised vertices span the turned box, not the level one)."""
    layout = make_layout(seed)
    (box,) = [i for i in layout.items if i.model.name == "junction_box"]
    assert 10 <= abs(box.roll_deg) <= 30
    truth = _components(truth_objects(layout, np.zeros(3)))
    assert truth[-1]["type"] == UNKNOWN and truth[-1]["roll_deg"] == pytest.approx(box.roll_deg, abs=1e-3)
    assert all("roll_deg" not in o for o in truth[:-1])
    wall = layout.wall(box.wall)
    surface = component(wall, box)
    raised = np.unique(surface.triangles.ravel())
    along, up, _ = wall.to_wall(surface.vertices[raised])
    turn = np.radians(box.roll_deg)
    across = (along - box.u) * np.cos(turn) + (up - box.v) * np.sin(turn)
    over = -(along - box.u) * np.sin(turn) + (up - box.v) * np.cos(turn)
    width, height = box.model.size_mm[0] / 1000, box.model.size_mm[1] / 1000
    step = max(2.0, max(box.model.size_mm[:2]) / 150.0) / 1000  # the heightfield's sample
    assert abs(np.ptp(across) - width) <= step and abs(np.ptp(over) - height) <= step


def test_sockets_and_switches_vary_over_seeds_and_the_library_is_not_the_scanned_product() -> None:
    from examples.building.components import Catalogue

    styles = [Catalogue(seed).style for seed in range(8)]
    sockets = [s.socket_mm for s in styles]
    assert all(7.0 <= s.socket_mm <= 14.0 and 2.0 <= abs(s.switch_mm - s.socket_mm) <= 4.0 for s in styles)
    assert max(sockets) - min(sockets) > 3.0 and len({s.plate for s in styles}) == 8
    catalogue = Catalogue(5)
    drawn = next(m for m in catalogue.library if m.name == "switch_1gang")
    fitted = [catalogue.installed("switch_1gang") for _ in range(2)]
    assert all(not np.array_equal(m.depth(1.0), drawn.depth(1.0)) for m in fitted)
    assert not np.array_equal(fitted[0].colour(1.0), fitted[1].colour(1.0))
    again = Catalogue(5)
    np.testing.assert_array_equal(again.installed("switch_1gang").depth(1.0), fitted[0].depth(1.0))
