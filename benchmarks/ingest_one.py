"""Read one file in a fresh process and print seconds and memory as JSON (so peak memory is this read's)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def status_mb(field: str) -> float:
    """VmRSS (now) or VmHWM (peak) of this process; unlike ru_maxrss, not inherited across exec."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return 0.0


def _asis(path: str) -> int:
    from pipeline.io import read_scans

    return sum(s.n_points for s in read_scans([Path(path)]).scans)


def _open3d(path: str) -> int:
    import open3d as o3d

    return len(o3d.t.io.read_point_cloud(Path(path)).point.positions)


def _laspy(path: str) -> int:
    import laspy

    return len(laspy.read(path).X)


def _laspy_arrays(path: str) -> int:
    """laspy.read plus the scaled coordinates and colours a caller needs: the like-for-like baseline."""
    import laspy
    import numpy as np

    las = laspy.read(path)
    arrays = [np.asarray(a) for a in (las.x, las.y, las.z, las.red, las.green, las.blue)]
    return len(arrays[0])


def _pye57(path: str) -> int:
    import pye57

    return len(pye57.E57(path).read_scan_raw(0)["cartesianX"])


_BARE = {"ply": _open3d, "las": _laspy, "las-arrays": _laspy_arrays, "e57": _pye57}


def main(kind: str, path: str, mode: str) -> None:
    import laspy  # noqa: F401  imports are paid before the clock starts, in both modes
    import open3d  # noqa: F401
    import pye57  # noqa: F401

    import pipeline.io  # noqa: F401

    baseline = status_mb("VmRSS")
    read = _asis if mode == "asis" else _BARE[kind]
    read(path)  # warm the page cache and allocator; the timed read below is the steady state
    started = time.perf_counter()
    points = read(path)
    seconds = time.perf_counter() - started
    peak = status_mb("VmHWM")
    if mode == "asis":  # a contained reader's child (Open3D, lazrs, libE57) holds memory too
        from pipeline.contained import last_child_growth_mb

        peak += last_child_growth_mb()
    print(json.dumps({"points": int(points), "seconds": seconds, "peak_mb": peak - baseline}))


if __name__ == "__main__":
    main(*sys.argv[1:4])
