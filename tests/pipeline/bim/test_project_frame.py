"""`asis align`: a project of the example corridor put into its design's site frame, and what follows from it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from examples.building.plan import make_plan
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.library import load_library
from pipeline.project import open_project
from tests.pipeline.bim.planted_design import moved, plan_walls, site_frame

FRAME = site_frame(37.0, (35.0, -12.5, 0.4))


@pytest.fixture(scope="module")
def walled(small_example, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the shared example project with its walls computed, once for this module."""
    from pipeline.survey import project_walls

    folder = tmp_path_factory.mktemp("walled") / "corridor"
    shutil.copytree(small_example.folder, folder)
    project_walls(open_project(folder))
    return folder


@pytest.fixture()
def project(walled: Path, tmp_path: Path) -> Path:
    """A copy of that project (its caches too), which the test may change."""
    folder = tmp_path / "corridor"
    shutil.copytree(walled, folder)
    return folder


def _design(path: Path, walls: list[dict]) -> Path:
    write_ifc(path, build_ifc(moved(walls, FRAME), [], load_library(), project_name="design"))
    return path


def _truth_walls(project: Path) -> list[dict]:
    return [{k: v for k, v in w.items() if k != "openings"}
            for w in json.loads((project / "truth_walls.json").read_text())["walls"]]


def _pairs(project: Path, path: Path) -> Path:
    """Three corners of the corridor picked in the scans and in the design, a few mm apart as picks are."""
    walls = _truth_walls(project)
    corners = [np.asarray(walls[0]["origin"]), np.asarray(walls[1]["origin"]),
               np.asarray(walls[0]["origin"]) + [0.0, 0.0, walls[0]["height"]]]
    noise = np.random.default_rng(0).normal(0.0, 0.003, (3, 3))
    picked = [[list(c), list(FRAME[:3, :3] @ c + FRAME[:3, 3] + e)] for c, e in zip(corners, noise)]
    path.write_text(json.dumps(picked))
    return path


def test_align_puts_every_output_in_the_design_frame(project: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A corridor is a box: its walls fit the design turned by 180° as well, so it takes three picked point
    pairs, which ICP then refines."""
    from app.cli import main

    (project / "detections.json").write_text("{}")  # made in the scans' frame
    truth_walls = _truth_walls(project)
    truth = json.loads((project / "truth.json").read_text())["objects"]
    design = _design(tmp_path / "design.ifc", truth_walls)
    assert main(["align", str(project), "--design", str(design)]) == 2
    assert "fit the design in two places about equally well" in capsys.readouterr().err
    pairs = _pairs(project, tmp_path / "pairs.json")
    assert main(["align", str(project), "--design", str(design), "--pairs", str(pairs)]) == 0
    printed = capsys.readouterr()
    assert "aligned to design.ifc (pairs): turned +37.0" in printed.out
    assert "detections.unaligned.json: kept" in printed.err and not (project / "detections.json").exists()
    assert not (project / "truth_walls.json").exists() and (project / "truth_walls.unaligned.json").exists()
    carried = json.loads((project / "truth.json").read_text())["objects"][0]
    expected = FRAME[:3, :3] @ np.asarray(truth[0]["center"]) + FRAME[:3, 3]
    assert np.linalg.norm(np.asarray(carried["center"]) - expected) < 0.01, "truth.json is in the design's frame"
    record = open_project(project).record
    assert record.alignment is not None and record.alignment.designs == [str(design.resolve())]
    matrix = np.asarray(record.alignment.matrix)
    yaw = np.degrees(np.arctan2(matrix[1, 0], matrix[0, 0]))
    assert yaw == pytest.approx(37.0, abs=0.05)
    centre = np.array([6.0, 1.2, 1.2, 1.0])  # inside the corridor
    assert np.linalg.norm((matrix - FRAME) @ centre) < 0.005
    assert record.alignment.rms_mm is not None and record.alignment.rms_mm < 5
    assert (project / "align" / "plan.png").read_bytes()[:4] == b"\x89PNG"

    assert main(["walls", str(project)]) == 0  # read again, in the design's frame
    from pipeline.wallcache import cached_wall_set

    wall_set = cached_wall_set(open_project(project))
    assert wall_set is not None
    designed = moved(truth_walls, FRAME)
    for wall in (image.record for image in wall_set.images):
        normal, origin = np.asarray(wall.normal), np.asarray(wall.origin)
        offsets = [abs(float((origin - np.asarray(d["origin"])) @ normal)) for d in designed
                   if float(np.asarray(d["normal"]) @ normal) > 0.999]
        assert offsets and min(offsets) < 0.01, f"{wall.id} lies on a designed wall"

    from app.project_session import ProjectSession

    session = ProjectSession(open_project(project))
    overlay = session.design_overlay()
    assert overlay is not None and overlay.designs == ["design.ifc"]
    assert len(overlay.segments) >= 4 * 4 and np.isfinite(overlay.segments).all()
    residuals = session.design_residuals()
    assert set(residuals) == set(session.walls) and all(r is not None and r < 5 for r in residuals.values())


def test_align_refuses_another_building_and_a_reviewed_project(project: Path, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli import main
    from app.store import ReviewStore

    before = (project / "project.json").read_bytes()
    other = _design(tmp_path / "other.ifc", plan_walls(make_plan(5)))
    assert main(["align", str(project), "--design", str(other)]) == 2
    error = [line for line in capsys.readouterr().err.splitlines() if line.startswith("asis:")]
    assert len(error) == 1 and error[0].startswith("asis: the scans "), "one line, after the progress lines"
    assert (project / "project.json").read_bytes() == before and not (project / "align").exists()
    store = ReviewStore(project / "review.sqlite")
    store.record("reviewer", "detection", "d-1", "confirm", {"status": "proposed"}, {"status": "confirmed"})
    design = _design(tmp_path / "design.ifc", _truth_walls(project))
    assert main(["align", str(project), "--design", str(design)]) == 2
    assert "has review decisions" in capsys.readouterr().err
    assert (project / "project.json").read_bytes() == before
