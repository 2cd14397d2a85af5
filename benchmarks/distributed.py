"""Distribution benchmark (issue 11, part 4): per-wall detection on a local Dask cluster of 1 and 2 workers.

Target: 2 workers ≥ 1.7× faster than 1 on this 2-core machine. The walls are planted (library objects pasted
on plain 6 m × 2.7 m walls at 5 mm/px, `tests/pipeline/synthetic.planted_wall_set`), saved as a wall cache the
workers read, as they read a project's. Both clusters are started and warmed up (imports, templates) before
the timed runs, so the figure is the per-wall stage's, not the clusters' start-up (about 1.5 s each).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from pipeline.distributed import Cluster, Connection
from pipeline.library import Library, load_library
from pipeline.models import DetectParams, OrthoParams, WallParams
from pipeline.run import DetectionRun, detect
from pipeline.wallcache import load_wall_set, save_wall_set
from tests.pipeline.synthetic import planted_wall_set

WALLS = 8


def speed_up(folder: Path, walls: int = WALLS, repeats: int = 2) -> None:
    library = load_library()
    cache = folder / "distributed-walls"
    cache.mkdir(parents=True, exist_ok=True)
    save_wall_set(cache, planted_wall_set(walls, library, width_m=6.0, height_m=2.7, per_wall=6, seed=5),
                  WallParams(), OrthoParams())
    wall_set = load_wall_set(cache, np.zeros(3))
    assert wall_set is not None
    print(f"\n== per-wall detection on a local Dask cluster: {walls} walls of 6 × 2.7 m at 5 mm/px, "
          f"{len(library.entries)} library objects ==")
    started = time.perf_counter()
    serial = detect(wall_set, library)
    serial_s = time.perf_counter() - started
    print(f"in-process, serial: {serial_s:.1f} s ({len(serial.detections)} detections)")
    with Connection(Cluster(workers=1)) as one, Connection(Cluster(workers=2)) as two:
        clusters = {1: one, 2: two}
        for workers, connection in clusters.items():  # warm up every worker: imports, templates
            detect(wall_set, library, walls=[w.record.id for w in wall_set.images[:workers]], cluster=connection,
                   cache=cache)
        seconds = {1: float("inf"), 2: float("inf")}
        same = {1: True, 2: True}
        for _ in range(repeats):  # interleaved, best of `repeats`: other work on the machine slows both alike
            for workers, connection in clusters.items():
                started = time.perf_counter()
                run = detect(wall_set, library, cluster=connection, cache=cache)
                seconds[workers] = min(seconds[workers], time.perf_counter() - started)
                same[workers] &= _document(run, library) == _document(serial, library)
    for workers, best in seconds.items():
        print(f"{workers} worker{'s' if workers > 1 else ''}: {best:.1f} s (best of {repeats}; detections "
              f"{'identical to' if same[workers] else 'DIFFERENT from'} the serial run)")
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"speed-up 2 workers vs 1: {seconds[1] / seconds[2]:.2f}×; target ≥ 1.7× (load average {load}: other work "
          f"on the {os.cpu_count()} cores takes from both)")


def _document(run: DetectionRun, library: Library) -> str:
    return run.document(DetectParams(), library).model_dump_json()


if __name__ == "__main__":
    speed_up(Path("bench-out"))
