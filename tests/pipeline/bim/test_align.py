"""Aligning scans to an as-designed IFC: a building's design is moved into a known site frame and the scans of
it, in their own frame (noise, furniture, shadows, walls not scanned), are brought back onto it."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from examples.building.plan import Plan, make_plan
from pipeline.bim.align import AlignParams, align_to_design, alignment_from_pairs, measure_alignment
from pipeline.bim.align_picture import DESIGN_BGR, FITTED_BGR, FOOTER_PX, LOOSE_BGR, plan_picture
from pipeline.bim.surfaces import DesignSurfaces, read_design_surfaces
from pipeline.contained import NativeCrash
from pipeline.errors import AsisError
from tests.pipeline.bim.planted_design import SLAB_M, plan_walls, scan_points, site_frame, write_design

FRAMES = {"37°": site_frame(37.0, (1234.5, -567.8, 12.3)), "179.7°": site_frame(179.7, (-3456.7, 8901.2, -45.6))}
NOT_SCANNED = ("S1-R3-F2", "S2-R1-F4", "S2-R4-F3")
"""Faces the survey did not reach."""
MISMATCH = (r"^the scans do not match the design: \d+ % of the scanned wall area lies on a designed wall "
            r"\(need 50 %\)(, RMS \d+ mm( \(at most 30 mm\))?)?$")


@pytest.fixture(scope="module")
def plan() -> Plan:
    return make_plan(0)


@pytest.fixture(scope="module")
def scan(plan: Plan) -> tuple[list[dict], np.ndarray]:
    """The scanned walls (planes off by their fit's ~1.5 mm) and points of the building, in its own frame."""
    rng = np.random.default_rng(5)
    walls = [w for w in plan_walls(plan) if w["id"] not in NOT_SCANNED]
    points = scan_points(plan, points=150_000, walls=walls, furniture=40, holes=15, seed=1)
    for wall in walls:
        wall["origin"] = (np.asarray(wall["origin"]) + np.asarray(wall["normal"]) * rng.normal(0, 0.0015)).tolist()
    return walls, points


@pytest.fixture(scope="module")
def designs(plan: Plan, tmp_path_factory: pytest.TempPathFactory) -> dict[str, DesignSurfaces]:
    folder = tmp_path_factory.mktemp("designs")
    return {name: read_design_surfaces([write_design(folder / f"design-{k}.ifc", plan, matrix)])
            for k, (name, matrix) in enumerate(FRAMES.items())}


def _errors(found: np.ndarray, planted: np.ndarray) -> tuple[float, float]:
    """(yaw error in degrees, translation error in mm at the building's origin corner)."""
    difference = found @ np.linalg.inv(planted)
    return abs(float(np.degrees(np.arctan2(difference[1, 0], difference[0, 0])))), float(
        np.linalg.norm(found[:3, 3] - planted[:3, 3]) * 1000)


def _crash(path: Path, *, progress: object = None) -> None:
    os.kill(os.getpid(), signal.SIGSEGV)


def test_design_surfaces_hold_walls_slabs_and_the_walls_planar_faces(designs: dict[str, DesignSurfaces],
                                                                      plan: Plan) -> None:
    surfaces = designs["37°"]
    assert sorted(set(surfaces.classes)) == ["IfcSlab", "IfcWall"]
    assert surfaces.classes.count("IfcSlab") == len(plan.storeys) + 1
    faces = surfaces.faces
    # each physical wall has its two long sides as faces, none of its ends or top
    assert len(faces) == 2 * surfaces.classes.count("IfcWall")
    assert np.allclose(faces.normal[:, 2], 0) and np.allclose(np.linalg.norm(faces.normal, axis=1), 1)
    assert {surfaces.classes[e] for e in faces.element} == {"IfcWall"}
    # the design is in the site frame: its normals turned by 37° from the plan's axes
    turned = np.mod(np.degrees(np.arctan2(faces.normal[:, 1], faces.normal[:, 0])) - 37.0, 90.0)
    assert np.all(np.minimum(turned, 90 - turned) < 1e-6)


def test_reading_design_surfaces_is_contained(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plan: Plan) -> None:
    import pipeline.bim.surfaces

    path = write_design(tmp_path / "crash.ifc", plan, np.eye(4), slabs=False)
    monkeypatch.setattr(pipeline.bim.surfaces, "_read_surfaces", _crash)
    with pytest.raises(NativeCrash, match=r"^crash.ifc: IfcOpenShell crashed reading this file \(SIGSEGV\)"):
        read_design_surfaces([path])


@pytest.mark.parametrize("frame", FRAMES)
def test_a_planted_site_frame_is_recovered(frame: str, scan: tuple[list[dict], np.ndarray],
                                           designs: dict[str, DesignSurfaces]) -> None:
    walls, points = scan
    cupboard = {"id": "cupboard", "origin": [1.0, 1.0, 0.0], "u": [1.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0],
                "width": 1.0, "height": 1.8}
    alignment = align_to_design([*walls, cupboard], points, designs[frame])
    yaw_error, shift_error = _errors(alignment.matrix, FRAMES[frame])
    assert yaw_error <= 0.05 and shift_error <= 5.0, (yaw_error, shift_error)
    assert alignment.rms_mm is not None and alignment.rms_mm <= 5.0
    assert alignment.angle_deg is not None and alignment.angle_deg <= 0.1
    assert alignment.correspondences > 5000 and alignment.point_rms_mm is not None and alignment.point_rms_mm < 5
    fits = {fit.id: fit for fit in alignment.walls}
    assert fits["cupboard"].residual_mm is None and fits["cupboard"].global_id is None
    assert all(fits[w["id"]].residual_mm is not None and fits[w["id"]].residual_mm <= 7.0 for w in walls)
    area = sum(w["width"] * w["height"] for w in walls)
    assert alignment.overlap == pytest.approx(area / (area + 1.8), abs=0.005)


def test_walls_alone_fix_the_frame(scan: tuple[list[dict], np.ndarray], designs: dict[str, DesignSurfaces]) -> None:
    """Without points the walls' planes fix yaw and plan position, and their bottoms the height."""
    walls, _ = scan
    alignment = align_to_design(walls, np.zeros((0, 3)), designs["179.7°"])
    yaw_error, shift_error = _errors(alignment.matrix, FRAMES["179.7°"])
    assert yaw_error <= 0.05 and shift_error <= 5.0, (yaw_error, shift_error)
    assert alignment.correspondences == 0


def test_the_floors_set_the_height_when_the_walls_stand_in_the_slabs(plan: Plan, tmp_path: Path,
                                                                     scan: tuple[list[dict], np.ndarray]) -> None:
    """A design whose walls start at the slab's underside, 0.2 m below the floor: their bottoms mislead, the
    floors do not."""
    walls, _ = scan
    sunk = [w | {"origin": [*w["origin"][:2], w["origin"][2] - SLAB_M], "height": w["height"] + SLAB_M}
            for w in plan_walls(plan)]
    design = read_design_surfaces([write_design(tmp_path / "sunk.ifc", plan, FRAMES["37°"], walls=sunk)])
    alignment = align_to_design(walls, np.zeros((0, 3)), design)
    yaw_error, shift_error = _errors(alignment.matrix, FRAMES["37°"])
    assert yaw_error <= 0.05 and shift_error <= 5.0, (yaw_error, shift_error)


@pytest.mark.parametrize("seed", [2, 3])
def test_the_scans_of_another_building_are_refused(seed: int, scan: tuple[list[dict], np.ndarray],
                                                   tmp_path: Path) -> None:
    walls, points = scan
    other = read_design_surfaces([write_design(tmp_path / "other.ifc", make_plan(seed), FRAMES["37°"])])
    with pytest.raises(AsisError, match=MISMATCH):
        align_to_design(walls, points, other)


def test_parallel_walls_are_refused(scan: tuple[list[dict], np.ndarray], designs: dict[str, DesignSurfaces]) -> None:
    walls, points = scan
    parallel = [w for w in walls if abs(w["normal"][1]) > 0.99]
    with pytest.raises(AsisError, match=r"^the scanned walls are all parallel \(facing 90° or 270°\): where they "
                                        r"lie along their length is not determined; align the scans from three or "
                                        r"more point pairs instead$"):
        align_to_design(parallel, points, designs["37°"])


def test_a_symmetric_design_is_refused_as_ambiguous(tmp_path: Path, plan: Plan) -> None:
    """A plain box room fits turned by a half turn as well as not: no placement may be guessed."""
    room = [{"id": f"B{k}", "origin": o, "u": u, "normal": n, "width": w, "height": 2.7} for k, (o, u, n, w) in
            enumerate([([6.0, 0, 0], [-1, 0, 0], [0, 1, 0], 6.0), ([6.0, 4.0, 0], [0, -1, 0], [-1, 0, 0], 4.0),
                        ([0, 4.0, 0], [1, 0, 0], [0, -1, 0], 6.0), ([0, 0, 0], [0, 1, 0], [1, 0, 0], 4.0)])]
    design = read_design_surfaces([write_design(tmp_path / "box.ifc", plan, FRAMES["37°"], slabs=False,
                                                walls=room)])
    with pytest.raises(AsisError, match=r"^the scans fit the design in two places about equally well \(100 % and "
                                        r"100 % of the scanned wall area, yaw .*\): align them from three or more "
                                        r"point pairs instead$"):
        align_to_design(room, np.zeros((0, 3)), design)


def test_point_pairs_give_the_planted_frame(scan: tuple[list[dict], np.ndarray],
                                            designs: dict[str, DesignSurfaces]) -> None:
    rng = np.random.default_rng(3)
    planted = FRAMES["37°"]
    picked = np.array([[0.2, 0.3, 0.1], [10.4, 0.5, 1.2], [9.8, 7.5, 2.6], [0.4, 8.1, 4.0]])
    design = picked @ planted[:3, :3].T + planted[:3, 3] + rng.normal(0, 0.002, picked.shape)
    for level in (True, False):
        pairs = alignment_from_pairs(picked, design, level=level)
        yaw_error, shift_error = _errors(pairs.matrix, planted)
        assert yaw_error <= 0.05 and shift_error <= 10.0, (level, yaw_error, shift_error)
        assert len(pairs.residuals_mm) == 4 and max(pairs.residuals_mm) < 8 and pairs.rms_mm < 6
    # the pairs' transform, refined on the walls and points (a float32 cloud about its world offset, as a
    # project holds it), is the planted one to the millimetre
    walls, points = scan
    offset = np.array([512.0, -230.0, 4.0])
    local = (points - offset).astype(np.float32)
    refined = align_to_design(walls, local, designs["37°"], initial=pairs.matrix, points_offset=offset)
    assert refined.correspondences > 5000 and refined.point_rms_mm is not None and refined.point_rms_mm < 5
    yaw_error, shift_error = _errors(refined.matrix, planted)
    assert yaw_error <= 0.05 and shift_error <= 5.0, (yaw_error, shift_error)


def test_degenerate_or_wrong_pairs_are_refused() -> None:
    planted = FRAMES["37°"]
    line = np.array([[0.0, 0, 0], [1.0, 1, 0.5], [2.0, 2, 1.0], [3.0, 3, 1.5]])
    with pytest.raises(AsisError, match=r"^the scan points of the pairs lie on one line \(0 mm RMS off it\): the "
                                        r"turn about it is not determined; pick a point off that line$"):
        alignment_from_pairs(line, line @ planted[:3, :3].T + planted[:3, 3])
    with pytest.raises(AsisError, match=r"^aligning from point pairs needs three or more pairs \(got 2\)$"):
        alignment_from_pairs(line[:2], line[:2])
    triangle = np.array([[0.0, 0, 0], [5.0, 0, 0], [0.0, 4, 0], [5.0, 4, 2.0]])
    wrong = triangle @ planted[:3, :3].T + planted[:3, 3]
    wrong[2] += [0.4, 0.0, 0.0]
    with pytest.raises(AsisError, match=r"^point pair 3 lies \d+ mm from where the other pairs put it \(at most "
                                        r"50 mm\): a point picked wrong\?$"):
        alignment_from_pairs(triangle, wrong)


def test_measure_and_picture_show_a_misplaced_frame(scan: tuple[list[dict], np.ndarray],
                                                    designs: dict[str, DesignSurfaces]) -> None:
    walls, _ = scan
    shifted = FRAMES["37°"].copy()
    # 15 mm along the normals of one family of walls: those are 15 mm off, the others as they were
    shifted[:3, 3] += 0.015 * np.array([np.cos(np.deg2rad(37)), np.sin(np.deg2rad(37)), 0.0])
    measured = measure_alignment(shifted, walls, designs["37°"])
    residuals = [fit.residual_mm for fit in measured.walls if fit.residual_mm is not None]
    assert len(residuals) == len(walls) and measured.overlap > 0.99
    assert sum(13 < r < 17 for r in residuals) > 10 and sum(r < 5 for r in residuals) > 10
    assert measured.rms_mm is not None and 5 < measured.rms_mm < 15
    png = plan_picture(measured, walls, designs["37°"], max_px=900)
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert max(image.shape[:2]) <= 900 + FOOTER_PX
    packed = np.unique(image.reshape(-1, 3).astype(np.int64) @ np.array([1, 256, 65536]))
    for colour in (DESIGN_BGR, FITTED_BGR, LOOSE_BGR):
        assert colour[0] + 256 * colour[1] + 65536 * colour[2] in packed, colour


def test_params_are_frozen_and_checked() -> None:
    with pytest.raises(ValidationError, match="less than or equal to 1"):
        AlignParams(min_overlap=1.5)
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        AlignParams.model_validate({"bogus": 1})
    with pytest.raises(ValidationError, match="frozen"):
        AlignParams().min_overlap = 0.2  # type: ignore[misc]


def test_a_real_models_faces_are_recovered_through_its_layers(shared_data: Path) -> None:
    """The duplex (IFC2X3, IfcWallStandardCase, coverings) has wall faces 57 and 95 mm in front of others: a
    scanned wall must be fitted to its own face, not pulled between them."""
    surfaces = read_design_surfaces([shared_data / "ifc" / "duplex.ifc"])
    assert {"IfcWallStandardCase", "IfcSlab", "IfcCovering"} <= set(surfaces.classes)
    faces = surfaces.faces
    rng = np.random.default_rng(0)
    walls = []
    for k in np.flatnonzero((faces.s_range[:, 1] - faces.s_range[:, 0] >= 1.0)
                            & (faces.z_range[:, 1] - faces.z_range[:, 0] >= 1.5)):
        if rng.random() < 0.3:  # not scanned
            continue
        origin = faces.normal[k] * faces.offset[k] + faces.u[k] * faces.s_range[k, 0]
        origin[2] = faces.z_range[k, 0]
        walls.append({"id": f"F{k}", "origin": origin, "u": faces.u[k], "normal": faces.normal[k],
                      "width": faces.s_range[k, 1] - faces.s_range[k, 0],
                      "height": faces.z_range[k, 1] - faces.z_range[k, 0]})
    planted = site_frame(23.4, (-812.3, 94.1, 3.2))
    inverse = np.linalg.inv(planted)
    scanned = [w | {"origin": inverse[:3, :3] @ w["origin"] + inverse[:3, 3], "u": inverse[:3, :3] @ w["u"],
                    "normal": inverse[:3, :3] @ w["normal"]} for w in walls]
    alignment = align_to_design(scanned, np.zeros((0, 3)), surfaces)
    centre = np.append(np.mean([w["origin"] for w in scanned], axis=0), 1.0)
    assert _errors(alignment.matrix, planted)[0] <= 0.001
    assert np.linalg.norm((alignment.matrix - planted) @ centre) <= 1e-4
    assert alignment.rms_mm is not None and alignment.rms_mm < 0.1
