"""Hardening figures: the fuzz suites' outcomes per format × mutation class, and what containment costs.

`fuzz_tables` runs every fuzz family (the same cases as `tests/fuzz`) in a fresh process of its own — a clean
parent to fork each case from, with its own forkserver — and prints, per format and mutation class: cases,
refused cleanly, read right, wrong or crashed, the worst memory growth and the time. A family is one entry of
`FAMILIES`: a module whose `python -m` run prints one JSON object per case with `format`, `mutation`,
`outcome` ("refused", "read" or "wrong"), `growth_mb` and `seconds`.

`containment_cost` reads a 5 M-point LAZ, E57 and PCD with the native reader contained (child process, points
spilled to a scratch file) and with the same code called in-process, in fresh processes, best of three; the
forkserver's one-time start (a fresh interpreter importing the readers, once per process) is shown apart.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

FAMILIES: dict[str, str] = {"scans": "tests.fuzz.scans", "documents": "tests.fuzz.documents"}
"""Fuzz families by name: the module that runs and judges its cases (scan readers; IFC, project, library, truth
and detections files)."""


def run(out: Path) -> None:
    """Every family's table, then the containment cost."""
    fuzz_tables()
    containment_cost(out)


def fuzz_tables() -> None:
    for family, module in FAMILIES.items():
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", module], capture_output=True, text=True, check=True)
        rows: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
        for row in map(json.loads, done.stdout.splitlines()):
            rows[row["format"], _mutation_class(row["mutation"])].append(row)
        _print_table(family, rows, time.perf_counter() - started)


def _mutation_class(mutation: str) -> str:
    for prefix in ("truncate", "flip", "count"):
        if mutation.startswith(prefix):
            return prefix
    if mutation in ("valid", "nonfinite"):
        return "valid/NaN"
    if mutation in ("wrong-extension", "directory", "folder", "odd-name", "non-utf8-name", "empty"):
        return "path/empty"
    return "format-specific"


def _print_table(family: str, rows: dict[tuple[str, str], list[dict[str, Any]]], seconds: float) -> None:
    every = [v for verdicts in rows.values() for v in verdicts]
    print(f"\n== fuzz: {family}, {len(every)} cases in {seconds:.1f} s (each read in a forked child) ==")
    columns = ("cases", "refused", "read", "wrong", "peak MB", "time s")
    print(f"{'format':<22} {'mutation':<16} " + " ".join(f"{c:>8}" for c in columns))
    for (kind, mutation), verdicts in sorted(rows.items()):
        print(f"{kind:<22} {mutation:<16} " + _cells(verdicts))
    print(f"{'all':<22} {'':<16} " + _cells(every) + "   target: 0 wrong")
    for row in every:
        if row["outcome"] == "wrong":
            print(f"  wrong: {row['id']}: {row['detail']}")


def _cells(verdicts: list[dict[str, Any]]) -> str:
    count = {o: sum(v["outcome"] == o for v in verdicts) for o in ("refused", "read", "wrong")}
    peak = max(v["growth_mb"] for v in verdicts)
    cells = (len(verdicts), count["refused"], count["read"], count["wrong"])
    return " ".join(f"{c:>8}" for c in cells) + f" {peak:8.0f} {sum(v['seconds'] for v in verdicts):8.1f}"


def containment_cost(out: Path, points: int = 5_000_000) -> None:
    files = _big_files(out, points)
    print(f"\n== containment cost, {points:,} points (fresh process each, best of 3; memory: peak above "
          "imports, caller + child) ==")
    print(f"{'file':<8} {'inline s':>9} {'contained s':>12} {'ratio':>6} {'inline MB':>10} {'contained MB':>13} "
          f"{'server start s':>15}")
    for kind, path in files.items():
        inline = min((_measure(path, "inline") for _ in range(3)), key=lambda r: r["seconds"])
        boxed = min((_measure(path, "contained") for _ in range(3)), key=lambda r: r["seconds"])
        print(f"{kind:<8} {inline['seconds']:9.2f} {boxed['seconds']:12.2f} "
              f"{boxed['seconds'] / inline['seconds']:6.2f} {inline['peak_mb']:10.0f} {boxed['peak_mb']:13.0f} "
              f"{boxed['start_s']:15.2f}")


def _big_files(out: Path, points: int) -> dict[str, Path]:
    import laspy
    import open3d as o3d

    from pipeline.io.e57 import write_e57

    out.mkdir(parents=True, exist_ok=True)
    files = {"laz": out / f"contained_{points}.laz", "e57": out / f"contained_{points}.e57",
             "pcd": out / f"contained_{points}.pcd"}
    if all(path.is_file() for path in files.values()):
        return files
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 30, (points, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (points, 3)).astype(np.uint8)
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.0001] * 3, [0.0] * 3
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T
    las.return_number[:], las.number_of_returns[:] = 1, 1
    las.write(str(files["laz"]))
    write_e57(files["e57"], [(xyz.astype(np.float64), rgb, None)])
    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor.from_numpy(xyz))
    cloud.point.colors = o3d.core.Tensor.from_numpy(rgb.astype(np.float32) / 255)
    o3d.t.io.write_point_cloud(files["pcd"], cloud)
    return files


def _measure(path: Path, mode: str) -> dict[str, Any]:
    done = subprocess.run([sys.executable, "-m", "benchmarks.fuzz", "measure", str(path), mode],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _measure_here(path: Path, mode: str) -> None:
    """One read in this fresh process: `inline` runs the contained function directly, as before containment."""
    from benchmarks.ingest_one import status_mb
    from pipeline import contained
    from pipeline.io import read_scans

    if mode == "inline":
        def direct(function: Callable[..., Any], /, *args: Any, progress: Any = None, **_: Any) -> Any:
            return function(*args, **({} if progress is None else {"progress": progress}))

        contained.run_contained = direct  # the readers call it through the module
    contained.preload("pipeline.io", "open3d")
    started = time.perf_counter()
    contained.run_contained(len, "", path=path, reader="warm-up")  # the forkserver is started once per process
    start_s = time.perf_counter() - started
    baseline = status_mb("VmRSS")
    started = time.perf_counter()
    points = sum(scan.n_points for scan in read_scans([path]).scans)
    seconds = time.perf_counter() - started
    peak = status_mb("VmHWM") - baseline + (contained.last_child_growth_mb() if mode == "contained" else 0.0)
    print(json.dumps({"points": points, "seconds": seconds, "peak_mb": peak, "start_s": start_s}))


if __name__ == "__main__":
    if sys.argv[1:2] == ["measure"]:
        _measure_here(Path(sys.argv[2]), sys.argv[3])
    else:
        run(Path("bench-out"))
