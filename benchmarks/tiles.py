"""The out-of-core tile store (issue 11): build memory bounded by its buffer, not by the project's size.

A 40 m corridor is scanned into PLY files (~0.4 points per cm² of its surfaces per station); a store is built
from 1 station and from 4, each in a fresh process. Targets: peak memory of the build (tracemalloc: arrays and
objects) the same (±25 %) for 4× the points, and below the in-memory read of the same files; reading a 10 m
wall's band well under a second. Peak RSS (anonymous memory) is printed too: it adds the allocators' slack.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from benchmarks.tiles_one import GEOREFERENCE
from pipeline.io.ply import write_ply

_LENGTH_M, _WIDTH_M, _HEIGHT_M = 40.0, 6.0, 3.0
_BUFFER_POINTS = 1 << 20


def _station(path: Path, points: int, seed: int) -> None:
    """Points spread over the corridor's floor, ceiling and walls in proportion to their areas."""
    rng = np.random.default_rng(seed)
    planes = [  # origin, u, v, size
        ((0, 0, 0), (1, 0, 0), (0, 1, 0), (_LENGTH_M, _WIDTH_M)),
        ((0, 0, _HEIGHT_M), (1, 0, 0), (0, 1, 0), (_LENGTH_M, _WIDTH_M)),
        ((0, 0, 0), (1, 0, 0), (0, 0, 1), (_LENGTH_M, _HEIGHT_M)),
        ((0, _WIDTH_M, 0), (1, 0, 0), (0, 0, 1), (_LENGTH_M, _HEIGHT_M)),
        ((0, 0, 0), (0, 1, 0), (0, 0, 1), (_WIDTH_M, _HEIGHT_M)),
        ((_LENGTH_M, 0, 0), (0, 1, 0), (0, 0, 1), (_WIDTH_M, _HEIGHT_M)),
    ]
    areas = np.array([size[0] * size[1] for *_, size in planes])
    counts = rng.multinomial(points, areas / areas.sum())
    parts = []
    for (origin, u, v, size), count in zip(planes, counts, strict=True):
        a, b = rng.uniform(0, size[0], count), rng.uniform(0, size[1], count)
        normal = np.cross(u, v)
        parts.append(np.asarray(origin) + np.outer(a, u) + np.outer(b, v) + np.outer(rng.normal(0, 0.002, count),
                                                                                     normal))
    xyz = np.concatenate(parts) + GEOREFERENCE
    write_ply(path, xyz, rng.integers(60, 200, (points, 3)).astype(np.uint8))


def _child(*args: str) -> dict:
    done = subprocess.run([sys.executable, "-m", "benchmarks.tiles_one", *args], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run(folder: Path, points_per_station: int = 3_000_000) -> None:
    folder = folder / "tiles"
    folder.mkdir(parents=True, exist_ok=True)
    files = [folder / f"station{k}.ply" for k in range(4)]
    for k, path in enumerate(files):
        if not path.is_file():
            _station(path, points_per_station, seed=k)
    print(f"\n== tile store: a 40 m corridor, {points_per_station:,} points per station, "
          f"buffer {_BUFFER_POINTS:,} points ==")
    results = {}
    for stations in (1, 4):
        store = folder / f"store{stations}"
        shutil.rmtree(store, ignore_errors=True)
        built = _child("build", str(store), str(_BUFFER_POINTS), *map(str, files[:stations]))
        whole = _child("memory", *map(str, files[:stations]))
        results[stations] = built
        rate, cpu_rate = built["points"] / built["seconds"] / 1e6, built["points"] / built["cpu_s"] / 1e6
        print(f"{stations} station(s), {built['points']:,} points: build {built['seconds']:.1f} s ({rate:.2f} M "
              f"points/s; CPU {built['cpu_s']:.1f} s, {cpu_rate:.2f} M points per CPU-second), {built['tiles']} "
              f"tiles, peak {built['peak_mb']:.0f} MB RSS ({built['traced_mb']:.0f} MB of arrays); the in-memory "
              f"read of the same files: {whole['seconds']:.1f} s, peak {whole['peak_mb']:.0f} MB RSS")
    growth = results[4]["traced_mb"] / max(results[1]["traced_mb"], 1.0)
    print(f"build peak of arrays for 4× the points: {growth:.2f}× (target ≤ 1.25; RSS "
          f"{results[4]['peak_mb'] / max(results[1]['peak_mb'], 1.0):.2f}×)")
    band = _child("band", str(folder / "store4"), "10")
    print(f"read_band of a 10 m × 3 m wall: {band['seconds'] * 1000:.0f} ms for {band['points']:,} points "
          f"({band['tiles']} of {band['of_tiles']} tiles opened, peak {band['peak_mb']:.0f} MB)")


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("bench-out"))
