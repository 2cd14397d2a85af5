"""Floor finishes as `asis detect` and the app's Run make them: from loose scan files (`asis detect SCAN…`) with the
colour gains the walls were imaged with; from a project with the gains kept with its walls in the wall cache (never
computed again; an older cache without them computes them once); their progress and Cancel; `asis evaluate`
scoring a loose run without a project.

The scene: a 3 × 2.5 m room far from the world origin, its floor parquet on x < 1.5 m and carpet beyond, seen by
two stations, the second's colours 0.7 times as bright (another exposure).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from examples.building.floors import FloorRegion, floor_look
from pipeline import survey, wallcache, wallimages
from pipeline.box_read import StoreBoxes
from pipeline.errors import Cancelled
from pipeline.finishes import floor_pieces, floors
from pipeline.finishes.cache import load_finish_map, load_seen
from pipeline.finishes.floor_image import storey_floors
from pipeline.io.ply import write_ply
from pipeline.models import BuildingTruth, TruthFinish, TruthFloorRegion, TruthRoom, TruthStorey
from pipeline.progress import Progress
from pipeline.project import Project, create_project
from pipeline.tiles import TileStore, project_store
from pipeline.wallcache import cache_folder, cached_wall_set
from pipeline.wallimages import WallSet
from tests.pipeline.synthetic import box_room, plane_points

SHIFT = np.array([2500.5, -4100.25, 30.0])
LENGTH, WIDTH, HEIGHT = 3.0, 2.5, 2.4
SPLIT = 1.5
"""Parquet on x < SPLIT (room metres), carpet beyond."""
BRIGHTNESS = (1.0, 0.7)
REGIONS = (FloorRegion("R", "S1", "parquet", (0.0, 0.0, SPLIT, WIDTH), (168.0, 120.0, 76.0), 0.1, True),
           FloorRegion("R", "S1", "carpet", (SPLIT, 0.0, LENGTH, WIDTH), (80.0, 90.0, 110.0), 0.0, True))


def _station(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points, colours and scanner position of station `k`: the box room with a floor as densely scanned as
    a scanner leaves it near its feet (6 mm), coloured by its finishes."""
    scan, _ = box_room(LENGTH, WIDTH, HEIGHT, seed=k, spacing=0.02, clutter=1000)
    rng = np.random.default_rng(10 + k)
    floor = plane_points(rng, (0, 0, 0), (1, 0, 0), (0, 1, 0), (LENGTH, WIDTH), 0.006, 0.001)
    xyz = np.vstack([np.asarray(scan.xyz, np.float64), floor])
    rgb = np.vstack([np.asarray(scan.rgb), np.zeros((len(floor), 3), np.uint8)]).astype(np.float64)
    on_floor = np.abs(xyz[:, 2]) < 0.01
    for region in REGIONS:
        x0, _, x1, _ = region.rect
        inside = on_floor & (xyz[:, 0] >= x0) & (xyz[:, 0] < x1)
        rgb[inside] = floor_look(region, xyz[inside, 0], xyz[inside, 1])
    origin = np.asarray(scan.origin) + (k - 0.5) * np.array([1.0, 0.4, 0.0])
    return xyz + SHIFT, np.clip(rgb * BRIGHTNESS[k], 0, 255).astype(np.uint8), origin + SHIFT


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """The two stations as PLY files, their positions in poses.json."""
    folder = tmp_path_factory.mktemp("floor-scene")
    poses = {}
    for k in range(2):
        xyz, rgb, origin = _station(k)
        write_ply(folder / f"s{k}.ply", xyz, rgb)
        poses[f"s{k}.ply"] = {"origin": origin.tolist()}
    (folder / "poses.json").write_text(json.dumps({"scans": poses}))
    return [folder / "s0.ply", folder / "s1.ply"]


def _truth() -> BuildingTruth:
    x, y, z = SHIFT
    room = TruthRoom(id="R", storey="S", name="Office", kind="office",
                     polygon=[(x, y), (x + LENGTH, y), (x + LENGTH, y + WIDTH), (x, y + WIDTH)],
                     finish=TruthFinish(paint=(200, 200, 200)),
                     floor=[TruthFloorRegion(finish=r.finish, x0=x + r.rect[0], y0=y + r.rect[1], x1=x + r.rect[2],
                                             y1=y + r.rect[3]) for r in REGIONS])
    return BuildingTruth(storeys=[TruthStorey(id="S", name="Ground", floor_z=z, ceiling_z=z + HEIGHT)],
                         rooms=[room], faces=[], walls=[])


class _Counted:
    """A module's `store_station_gains`, its calls counted."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, module: object) -> None:
        self.calls = 0
        real = module.store_station_gains  # type: ignore[attr-defined]

        def counted(*args, **kwargs):
            self.calls += 1
            return real(*args, **kwargs)

        monkeypatch.setattr(module, "store_station_gains", counted)


def test_loose_scans_classify_the_floor_with_the_walls_gains_and_evaluate_scores_it(
        scene: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    given: list[np.ndarray | None] = []
    real_image_floor = floor_pieces.image_floor

    def image_floor(*args, **kwargs):
        given.append(kwargs.get("gains"))
        return real_image_floor(*args, **kwargs)

    monkeypatch.setattr(floor_pieces, "image_floor", image_floor)
    out = tmp_path / "detections.json"
    assert main(["detect", *map(str, scene), "--no-unknowns", "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "floor of S1: " in printed.out and "floors " in printed.out
    assert "floor finishes: done" in printed.err  # the progress line (not a terminal: each stage's end)
    assert len(given) == 1  # the floor's one piece, imaged once (its colours' medians and its descriptors)
    assert given[0] is not None and given[0].shape == (2, 3)
    ratio = given[0][1] / given[0][0]  # the darker station's colours lifted to the other's
    assert np.all((ratio > 1.3) & (ratio < 1.6)), ratio
    document = json.loads(out.read_text())
    assert len(document["floors"]) == 1
    record = document["floors"][0]
    assert record["storey"] == "S1"
    np.testing.assert_allclose(record["origin"], SHIFT + [-0.05, -0.05, 0.0], atol=0.03)  # world, 5 cm margin
    areas: dict[str, float] = {}
    for region in record["regions"]:
        areas[region["finish"]] = areas.get(region["finish"], 0.0) + region["area_m2"]
    assert areas.get("parquet", 0.0) == pytest.approx(SPLIT * WIDTH, rel=0.2), areas
    assert areas.get("carpet", 0.0) == pytest.approx((LENGTH - SPLIT) * WIDTH, rel=0.2), areas

    (tmp_path / "truth.json").write_text('{"objects": []}')
    (tmp_path / "walls_truth.json").write_text(_truth().model_dump_json())
    assert main(["evaluate", str(out), "--truth", str(tmp_path / "truth.json"),
                 "--report", str(tmp_path / "report")]) == 0
    scored = json.loads(capsys.readouterr().out)["floors"]
    assert scored["walls"] == 1 and scored["accuracy"] >= 0.9, scored
    assert scored["storeys"] == [{"storey": "S1", "truth_storey": "S", "pixels": scored["pixels"],
                                  "accuracy": scored["accuracy"], "counted": "all"}]  # no project: every pixel
    assert scored["per_finish"]["parquet"]["recall"] >= 0.8 and scored["per_finish"]["carpet"]["recall"] >= 0.8
    report = (tmp_path / "report" / "report.md").read_text()
    assert "## Floor finishes" in report and "(floor-001.png)" in report
    assert (tmp_path / "report" / "floor-001.png").is_file()
    assert json.loads((tmp_path / "report" / "metrics.json").read_text())["floors"] == scored


@pytest.fixture(scope="module")
def walled(scene: list[Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Project, WallSet]:
    """The scene as a project, its walls computed (and cached) once."""
    project, _ = create_project(tmp_path_factory.mktemp("floor-project") / "project", scene)
    wall_set, reused = survey.project_walls(project)
    assert not reused and wall_set.gains is not None and wall_set.gains.shape == (2, 3)
    return project, wall_set


def test_a_projects_floors_take_the_gains_kept_with_its_walls_and_report_progress(
        walled: tuple[Project, WallSet], monkeypatch: pytest.MonkeyPatch) -> None:
    project, wall_set = walled
    computed = [_Counted(monkeypatch, module) for module in (wallcache, wallimages)]
    told: list[tuple[str, float]] = []
    cache = cache_folder(project)
    run = floors.project_floors(project, wall_set, cache, progress=Progress(lambda *update: told.append(update)))
    assert [c.calls for c in computed] == [0, 0]  # the floors take the walls' gains, never compute them again
    assert [r.storey for r in run.records] == ["S1"] and not run.warnings
    assert told == [("floor finishes: imaging S1: 0/1", 0.0), ("floor finishes: imaging S1: 1/1", 0.5),
                    ("floor finishes: classifying S1: 0/1", 0.5), ("floor finishes: classifying S1: 1/1", 1.0),
                    ("floor finishes", 1.0)]
    assert load_finish_map(cache, "floor-S1") is not None
    seen = load_seen(cache, "floor-S1")
    assert seen is not None and seen.shape == run.seen[0].shape and (seen == run.seen[0]).all()

    summary = json.loads((cache / "walls.json").read_text())  # as a wall cache written before it kept the gains
    kept = np.array(summary.pop("station_gains"), np.float32)
    np.testing.assert_array_equal(kept, wall_set.gains)  # exactly the gains the walls were imaged with
    (cache / "walls.json").write_text(json.dumps(summary))
    old = cached_wall_set(project)
    assert old is not None and old.gains is None
    floors.project_floors(project, old, cache)
    assert computed[0].calls == 1  # computed once, on the walls as they were ...
    reread = cached_wall_set(project)
    assert reread is not None and reread.gains is not None
    np.testing.assert_allclose(reread.gains, wall_set.gains, rtol=1e-6)  # ... and kept in walls.json
    floors.project_floors(project, reread, cache)
    assert computed[0].calls == 1


def test_cancel_stops_the_floors_between_a_storeys_steps(walled: tuple[Project, WallSet]) -> None:
    project, wall_set = walled
    cache = cache_folder(project)
    for path in cache.glob("floor-S1_*"):
        path.unlink()
    told: list[str] = []

    def tell(stage: str, fraction: float) -> None:
        told.append(stage)
        progress.cancel()  # Cancel pressed while the floor is imaged

    progress = Progress(tell)
    with pytest.raises(Cancelled):
        floors.project_floors(project, wall_set, cache, progress=progress)
    assert told == ["floor finishes: imaging S1: 0/1"]  # stopped before classifying
    assert load_finish_map(cache, "floor-S1") is None and load_seen(cache, "floor-S1") is None


def test_a_projects_floor_reads_its_tile_store_a_piece_at_a_time(walled: tuple[Project, WallSet],
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The storey's floor band is never read whole: each read is one piece's box (with its margin), and the map
    is the one the whole floor image gives."""
    project, wall_set = walled
    monkeypatch.setattr(floor_pieces, "PIECE_CELLS", 50)  # ≤ 1 m pieces: the 3.1 × 2.6 m floor in 3 × 4
    extents: list[np.ndarray] = []
    real_read_box = TileStore.read_box

    def read_box(store: TileStore, lo: np.ndarray, hi: np.ndarray, **options):
        extents.append(np.asarray(hi) - np.asarray(lo))
        return real_read_box(store, lo, hi, **options)

    monkeypatch.setattr(TileStore, "read_box", read_box)
    run = floors.project_floors(project, wall_set, cache_folder(project))
    monkeypatch.setattr(TileStore, "read_box", real_read_box)
    (floor,) = storey_floors(wall_set)
    pieces = floor_pieces.floor_pieces(floor, project.record.ortho.pixel_size_m, 4)
    assert len(pieces) == 12 and len(extents) == len(pieces)
    widest_m = (50 + 2 * floor_pieces.margin_cells(4, project.record.ortho.pinhole_px)) * 0.02 + 0.01
    assert max(float(e[:2].max()) for e in extents) <= widest_m < floor.bounds[2] - floor.bounds[0]
    store = project_store(project)
    image = floors.read_floor(StoreBoxes(store.folder), floor, project.record.ortho, gains=wall_set.gains)
    assert image is not None
    whole = floors.classify_floor(image)
    assert whole is not None and len(whole.regions) >= 2
    np.testing.assert_array_equal(run.maps[0].labels, whole.labels)
    assert run.maps[0].regions == whole.regions
    np.testing.assert_array_equal(run.seen[0], image.valid)
