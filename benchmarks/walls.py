"""Wall segmentation and rasterisation benchmarks (issue: walls and RGB-D orthoimages).

Targets: rasterising 10 M points into a 2400 × 540 wall image within 2× a bare `np.bincount` projection of
the same points; segmenting the 11 M-point, 3-station example corridor in < 10 s with < 4 GB peak memory.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pipeline.models import OrthoParams
from pipeline.ortho import rasterise
from pipeline.walls import Wall


def bare_projection(xyz: np.ndarray, rgb: np.ndarray, wall: Wall, pixel_size_m: float) -> np.ndarray:
    """The baseline: flat pixel index and one bincount per channel (mean colour and depth, no robustness)."""
    height, width = int(round(wall.height / pixel_size_m)), int(round(wall.width / pixel_size_m))
    local = xyz - wall.origin.astype(np.float32)
    col = np.floor(local @ (wall.u.astype(np.float32) / np.float32(pixel_size_m))).astype(np.int64)
    row = height - 1 - np.floor(local[:, 2] / np.float32(pixel_size_m)).astype(np.int64)
    keep = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    pixel = row[keep] * width + col[keep]
    count = np.bincount(pixel, minlength=height * width)
    depth = np.bincount(pixel, local[keep] @ wall.normal.astype(np.float32), minlength=height * width)
    channels = [np.bincount(pixel, rgb[keep, k], minlength=height * width) for k in range(3)]
    return np.stack([depth, *channels]) / np.maximum(count, 1)


def rasterisation() -> None:
    rng = np.random.default_rng(0)
    n = 10_000_000
    wall = Wall(np.zeros(3), np.array([0.0, 1.0, 0.0]), 12.0, 2.7, 0, 0.0)
    xyz = np.column_stack([-rng.uniform(0, 12.0, n), rng.normal(0, 0.003, n), rng.uniform(0, 2.7, n)])
    xyz = xyz.astype(np.float32)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    params = OrthoParams()
    timings = {}
    for name, run in (("bare bincount", lambda: bare_projection(xyz, rgb, wall, 0.005)),
                      ("asis rasterise", lambda: rasterise(xyz, rgb, wall, params))):
        run()
        best = min(_timed(run) for _ in range(3))
        timings[name] = best
    ratio = timings["asis rasterise"] / timings["bare bincount"]
    print(f"\n== rasterisation, {n:,} points into 2400 × 540 px (best of 3) ==")
    print(f"bare bincount projection {timings['bare bincount']:.2f} s, asis rasterise "
          f"{timings['asis rasterise']:.2f} s: ratio {ratio:.2f} (target ≤ 2)")


def segmentation(folder: Path) -> None:
    project = folder / "seed-0"
    if not (project / "project.json").is_file():
        from examples.building import generate_example

        generate_example(project, seed=0)
    done = subprocess.run([sys.executable, "-m", "benchmarks.segment_one", str(project)], capture_output=True,
                          text=True, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"\n== segmentation, example corridor ({result['points']:,} points, 3 stations) ==")
    print(f"load {result['load_s']:.2f} s, segment {result['segment_s']:.2f} s (target < 10 s), "
          f"{result['walls']} walls; orthoimages of all walls {result['images_s']:.2f} s; "
          f"peak memory {result['peak_mb']:.0f} MB (target < 4096 MB)")


def _timed(run) -> float:
    started = time.perf_counter()
    run()
    return time.perf_counter() - started
