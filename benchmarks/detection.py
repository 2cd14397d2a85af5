"""Detection benchmarks (issue: detection pipeline).

Targets: one 12 m × 2.7 m wall at 5 mm/px with a 10-object library detected in < 1.5 s; the 3-station example
from files to detections file in < 30 s; recall ≥ 0.90, precision ≥ 0.90 and median in-plane error ≤ 10 mm on
the example building and on five other seeds (layouts) of it.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pipeline.evaluate import TruthFile, evaluate
from pipeline.library import load_library
from pipeline.models import DetectParams
from pipeline.run import detect_on_wall
from pipeline.survey import project_walls

SEEDS = (0, 1, 2, 4, 7, 11, 31, 47)
"""0 is the bundled example. 1, 2, 4, 7 and 11 were looked at while tuning (at 0.15°); 31 and 47 never were."""


def accuracy(folder: Path) -> None:
    from examples.building import generate_example
    from pipeline.project import is_project, open_project
    from pipeline.run import detect

    print("\n== detection accuracy, example building and other seeds (default scanner resolution) ==")
    print(f"{'seed':>4} {'points':>11} {'truth':>5} {'TP':>3} {'FP':>3} {'FN':>3} {'recall':>7} {'precision':>9} "
          f"{'median mm':>9}  misses / false positives")
    totals: list[tuple[int, int, int, list[float]]] = []
    for seed in SEEDS:
        project_folder = folder / f"seed-{seed}"
        project = open_project(project_folder) if is_project(project_folder) else generate_example(project_folder,
                                                                                                     seed=seed)
        wall_set, _ = project_walls(project)
        library = load_library(project.library_folder)
        run = detect(wall_set, library)
        truth = TruthFile.model_validate_json((project.folder / "truth.json").read_text())
        result = evaluate(run.document(DetectParams(), library), truth)
        c = result.summary()["overall"]
        notes = [f"missed {t.type}" for t in result.missed] + [f"false {d.type}" for d in result.false]
        points = sum(s.points for s in project.record.scans)
        print(f"{seed:>4} {points:>11,} {len(truth.objects):>5} {c['tp']:>3} {c['fp']:>3} {c['fn']:>3} "
              f"{c['recall']:>7.3f} {c['precision']:>9.3f} {c['median_error_mm']:>9.1f}  {', '.join(notes)}")
        totals.append((c["tp"], c["fp"], c["fn"], [p.distance_mm for p in result.pairs]))
    tp, fp, fn = (sum(t[0] for t in totals), sum(t[1] for t in totals), sum(t[2] for t in totals))
    errors = [e for t in totals for e in t[3]]
    print(f" all {'':>11} {tp + fn:>5} {tp:>3} {fp:>3} {fn:>3} {tp / (tp + fn):>7.3f} {tp / (tp + fp):>9.3f} "
          f"{np.median(errors):>9.1f}  (targets: recall ≥ 0.90, precision ≥ 0.90, median ≤ 10 mm)")


def wall_speed(folder: Path) -> None:
    """Detection on the longest wall of the example, per stage."""
    from pipeline.project import open_project

    project = open_project(folder / "seed-0")
    wall_set, _ = project_walls(project)
    image = max(wall_set.images, key=lambda w: w.record.width)
    templates = load_library(project.library_folder).templates(0.005)
    detect_on_wall(image, templates, DetectParams(), 0.005)  # warm up
    best, stages = float("inf"), {}
    for _ in range(3):
        seconds: dict[str, float] = {}
        started = time.perf_counter()
        detect_on_wall(image, templates, DetectParams(), 0.005, seconds)
        elapsed = time.perf_counter() - started
        if elapsed < best:
            best, stages = elapsed, seconds
    per_stage = ", ".join(f"{k} {v:.2f} s" for k, v in stages.items())
    print(f"\n== detection on one wall: {image.record.width:.1f} × {image.record.height:.1f} m, "
          f"{image.rgb.shape[1]} × {image.rgb.shape[0]} px, {len(templates)} library objects ==")
    print(f"{best:.2f} s ({per_stage}); target < 1.5 s")


FLOOR_TARGET = 1.5
"""Issue 11: walls + orthoimages within 1.5× the floor of the work (reading the files, one bincount per wall)."""


def walls_against_the_floor(folder: Path) -> None:
    """Reading the example's scans and finding and imaging its walls, against the floor of that work: the same
    reading plus, per wall found, one `np.bincount` of its band's points into its pixels. Wall and CPU seconds
    (the machine is often shared); the stages' modules are imported first, as the suite has them by now."""
    import open3d  # noqa: F401

    import pipeline.building  # noqa: F401
    from pipeline.io import read_scans
    from pipeline.models import OrthoParams
    from pipeline.ortho import pixel_index
    from pipeline.wallimages import build_wall_images
    from pipeline.walls import merged_cloud

    scans_files = sorted((folder / "seed-0" / "scans").glob("*.ply"))
    clock = _Clock()
    scan_set = read_scans(scans_files)
    read_s, read_cpu = clock.lap()
    wall_set = build_wall_images(scan_set.scans, scan_set.offset)
    walls_s, walls_cpu = clock.lap()
    xyz, _ = merged_cloud(scan_set.scans)
    clock.lap()
    for image in wall_set.images:
        _, pixel, _ = pixel_index(xyz, image.wall, OrthoParams())
        np.bincount(pixel, minlength=image.rgb.shape[0] * image.rgb.shape[1])
    raster_s, raster_cpu = clock.lap()
    ratio = (read_s + walls_s) / (read_s + raster_s)
    cpu_ratio = (read_cpu + walls_cpu) / (read_cpu + raster_cpu)
    points = sum(s.n_points for s in scan_set.scans)
    print(f"\n== walls + orthoimages against the floor ({points:,} points, {len(wall_set.images)} walls) ==")
    print(f"read {read_s:.1f} s + walls and orthoimages {walls_s:.1f} s, floor {read_s:.1f} s + one bincount per "
          f"wall {raster_s:.1f} s: {ratio:.2f}× the floor (target ≤ {FLOOR_TARGET}×: "
          f"{'met' if ratio <= FLOOR_TARGET else 'NOT met'}); CPU {read_cpu:.1f} + {walls_cpu:.1f} s against "
          f"{read_cpu:.1f} + {raster_cpu:.1f} s: {cpu_ratio:.2f}×")


class _Clock:
    """Wall and CPU seconds (this process, all threads) since the last lap."""

    def __init__(self) -> None:
        self._last = (time.perf_counter(), time.process_time())

    def lap(self) -> tuple[float, float]:
        now = (time.perf_counter(), time.process_time())
        wall_s, cpu_s = now[0] - self._last[0], now[1] - self._last[1]
        self._last = now
        return wall_s, cpu_s


def files_to_detections(folder: Path) -> None:
    """`asis detect` on the example's three PLY files, one shot, in a fresh process."""
    scans = sorted((folder / "seed-0" / "scans").glob("*.ply"))
    out = folder / "one-shot-detections.json"
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "app.cli", "detect", *map(str, scans), "--library",
                           str(folder / "seed-0" / "library"), "--out", str(out)], capture_output=True, text=True,
                          check=True)
    elapsed = time.perf_counter() - started
    print(f"\n== files to detections: asis detect on 3 station PLYs ==\n{done.stdout.strip().splitlines()[-1]}")
    print(f"wall clock {elapsed:.1f} s including interpreter start-up; target < 30 s")
