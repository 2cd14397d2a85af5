"""Ingestion throughput and peak memory, next to the bare library call (issue: foundation).

Target: within 1.3× of `open3d.t.io.read_point_cloud`, `laspy.read` and pye57's `read_scan_raw`; a 20 M-point
PLY read within 3× its raw point data.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import laspy
import numpy as np

from pipeline.io.e57 import write_e57
from pipeline.io.ply import write_ply

RAW_BYTES_PER_POINT = 15  # float32 xyz + uchar rgb, as a scanner writes PLY


def _files(folder: Path, n: int) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    files = {"ply": folder / f"bench_{n}.ply", "las": folder / f"bench_{n}.las", "e57": folder / f"bench_{n}.e57"}
    if all(p.is_file() for p in files.values()):
        return files
    xyz = rng.uniform(0, 30, (n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    write_ply(files["ply"], xyz, rgb)
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.0001] * 3, [0.0] * 3
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T
    las.write(str(files["las"]))
    write_e57(files["e57"], [(xyz.astype(np.float64), rgb, None)])
    return files


def _measure(kind: str, path: Path, mode: str) -> dict:
    done = subprocess.run([sys.executable, "-m", "benchmarks.ingest_one", kind, str(path), mode],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run(folder: Path) -> None:
    n = 10_000_000
    files = _files(folder, n)
    print(f"\n== ingestion, {n:,} points (steady state, best of 3 processes; memory: peak RSS above imports) ==")
    columns = ("asis s", "bare s", "ratio", "Mpts/s", "asis MB", "bare MB")
    print(f"{'format':<10} " + " ".join(f"{c:>8}" for c in columns) + "  baseline")
    baselines = {"ply": "open3d.t.io.read_point_cloud", "las": "laspy.read (raw records, unscaled)",
                 "las-arrays": "laspy.read + scaled x, y, z and colours", "e57": "pye57 read_scan_raw"}
    for kind, baseline in baselines.items():
        path = files[kind.split("-")[0]]
        ours = min((_measure(kind, path, "asis") for _ in range(3)), key=lambda r: r["seconds"])
        bare = min((_measure(kind, path, "bare") for _ in range(3)), key=lambda r: r["seconds"])
        ratio = ours["seconds"] / bare["seconds"]
        print(f"{kind:<10} {ours['seconds']:8.2f} {bare['seconds']:8.2f} {ratio:8.2f} "
              f"{ours['points'] / ours['seconds'] / 1e6:8.1f} {ours['peak_mb']:8.0f} {bare['peak_mb']:8.0f}  "
              f"{baseline}")
    big = folder / "bench_20M.ply"
    if not big.is_file():
        rng = np.random.default_rng(1)
        write_ply(big, rng.uniform(0, 30, (20_000_000, 3)).astype(np.float32),
                  rng.integers(0, 256, (20_000_000, 3)).astype(np.uint8))
    result = _measure("ply", big, "asis")
    raw_mb = 20_000_000 * RAW_BYTES_PER_POINT / 2**20
    print(f"20 M-point PLY: {result['seconds']:.2f} s, peak {result['peak_mb']:.0f} MB = "
          f"{result['peak_mb'] / raw_mb:.2f}× the raw point data ({raw_mb:.0f} MB); target < 3×")
