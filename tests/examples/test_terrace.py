"""The terrace of houses: separate buildings side by side, one project, ids prefixed by house, deterministic."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from examples.building.terrace import GAP_M, generate_terrace, terrace_houses
from pipeline.evaluate import TruthFile
from pipeline.geometry import WallFrame
from pipeline.models import BuildingTruth, read_json_model
from pipeline.project import Project, open_project

SEED = 4
STEP_DEG = 3.0
"""~180 k points a house."""


@pytest.fixture(scope="module")
def terrace(tmp_path_factory: pytest.TempPathFactory) -> Project:
    return generate_terrace(tmp_path_factory.mktemp("terrace") / "terrace", houses=2, seed=SEED,
                            angular_step_deg=STEP_DEG)


def _truth(project: Project) -> tuple[BuildingTruth, TruthFile]:
    return (read_json_model(project.folder / "walls_truth.json", BuildingTruth, "building truth"),
            read_json_model(project.folder / "truth.json", TruthFile, "truth file"))


def _footprints(project: Project) -> dict[str, tuple[float, float]]:
    """Each house's x extent from its faces' truth, outer walls included."""
    truth, _ = _truth(project)
    extents: dict[str, list[float]] = {}
    for face in truth.faces:
        frame = WallFrame.from_wall(face)
        ends = [frame.to_world(u, 0.0, -face.thickness)[0] for u in (0.0, face.width)]
        extents.setdefault(face.id.split("-")[0], []).extend(ends)
    return {house: (min(xs), max(xs)) for house, xs in extents.items()}


def test_houses_stand_apart_each_its_own_plan() -> None:
    houses = terrace_houses(4, SEED)
    spans = [(h.shift[0] - h.house.plan.outer_thickness, h.shift[0] + h.house.plan.length
              + h.house.plan.outer_thickness) for h in houses]
    for (_, east), (west, _) in zip(spans, spans[1:]):
        assert west - east == pytest.approx(GAP_M)
    assert len({(h.house.plan.length, h.house.plan.depth) for h in houses}) == 4
    assert [h.prefix for h in houses] == ["H1-", "H2-", "H3-", "H4-"]


def test_ids_are_unique_and_prefixed_by_house(terrace: Project) -> None:
    truth, objects = _truth(terrace)  # BuildingTruth refuses repeated ids and dangling references
    ids = [*(s.id for s in truth.storeys), *(r.id for r in truth.rooms), *(f.id for f in truth.faces),
           *(w.id for w in truth.walls)]
    assert {i.split("-")[0] for i in ids} == {"H1", "H2"}
    assert any(f.id.startswith("H2-S1-R") and f.id.endswith("-F2") for f in truth.faces)
    object_ids = [o.id for o in objects.objects]
    assert len(set(object_ids)) == len(object_ids) and {i.split("-")[0] for i in object_ids} == {"H1", "H2"}
    names = [s.name for s in terrace.record.scans]
    assert len(set(names)) == len(names) and {n.split("-")[0] for n in names} == {"H1", "H2"}
    footprints = _footprints(terrace)
    assert footprints["H1"][1] + GAP_M == pytest.approx(footprints["H2"][0])


def test_truth_objects_lie_on_their_face_in_their_house(terrace: Project) -> None:
    truth, objects = _truth(terrace)
    faces = {f.id: f for f in truth.faces}
    assert len(objects.objects) >= 120
    for obj in objects.on_walls():  # free-standing objects stand in their rooms, on no face
        assert obj.wall is not None and obj.wall.split("-")[0] == obj.id.split("-")[0]
        face = faces[obj.wall]
        s, t, depth = WallFrame.from_wall(face).to_wall(np.array(obj.center))
        assert abs(depth) < 1e-3 and 0 < s < face.width and 0 < t < face.height


def test_stations_scan_only_their_own_house(terrace: Project) -> None:
    truth, _ = _truth(terrace)
    footprints = _footprints(terrace)
    points: dict[str, list[np.ndarray]] = {"H1": [], "H2": []}
    for scan in terrace.load_scans():
        house = scan.name.split("-")[0]
        world = np.asarray(scan.xyz, np.float64) + terrace.offset
        west, east = footprints[house]
        assert west - 0.4 < world[:, 0].min() and world[:, 0].max() < east + 0.4, scan.name  # outliers: ≤ 0.3 m
        points[house].append(world)
    for house, clouds in points.items():  # and the truth is where the scans see the walls
        cloud = np.concatenate(clouds)
        faces = [f for f in truth.faces if f.id.startswith(f"{house}-")]
        seen = 0
        for face in faces:
            s, t, depth = WallFrame.from_wall(face).to_wall(cloud)
            on = (np.abs(depth) < 0.02) & (s > 0.2) & (s < face.width - 0.2) & (t > 0.2) & (t < face.height - 0.2)
            seen += bool(on.sum() >= 30 and np.median(np.abs(depth[on])) < 0.004)
        assert seen >= 0.8 * len(faces), house


def test_same_seed_same_houses_whatever_their_number(terrace: Project, tmp_path: Path) -> None:
    alone = generate_terrace(tmp_path / "one", houses=1, seed=SEED, angular_step_deg=STEP_DEG)
    first = [s for s in terrace.record.scans if s.name.startswith("H1-")]
    assert [s.name for s in alone.record.scans] == [s.name for s in first]
    for record in first:
        assert (alone.folder / record.path).read_bytes() == (terrace.folder / record.path).read_bytes()
    poses = json.loads((terrace.folder / "scans" / "poses.json").read_text())["scans"]
    assert json.loads((alone.folder / "scans" / "poses.json").read_text())["scans"] == {
        name: pose for name, pose in poses.items() if name.startswith("H1-")}
    truth, objects = _truth(alone)
    full_truth, full_objects = _truth(terrace)
    assert truth.faces == [f for f in full_truth.faces if f.id.startswith("H1-")]
    assert objects.objects == [o for o in full_objects.objects if o.id.startswith("H1-")]
    other = terrace_houses(2, SEED + 1)
    assert other[1].house.plan.length != terrace_houses(2, SEED)[1].house.plan.length


def test_no_houses_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least one house"):
        generate_terrace(tmp_path / "none", houses=0, seed=SEED, angular_step_deg=STEP_DEG)


def test_cli_builds_a_terrace(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "terrace"
    assert main(["example", "--terrace", "2", str(out), "--angular-step-deg", "8", "--seed", "2"]) == 0
    project = open_project(out)
    assert project.record.name == "terrace" and {s.name[:3] for s in project.record.scans} == {"H1-", "H2-"}
    capsys.readouterr()
    assert main(["example", "--terrace", "0", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err == "asis: --terrace 0: a terrace needs at least one house\n"
