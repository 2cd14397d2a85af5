"""Build (or read) one tile store in a fresh process; print seconds and memory as JSON.

Peak memory is the peak of anonymous RSS (heap and arrays), sampled every 5 ms: the scan files are
memory-mapped by the PLY reader, and those file pages (clean, reclaimable page cache) would otherwise count
as the process's own.
"""

from __future__ import annotations

import json
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np

GEOREFERENCE = np.array([500_000.0, 4_000_000.0, 100.0])
"""Where the benchmark corridor stands: a georeferenced frame, so the store's offset is exercised."""


class AnonPeak:
    """The highest RssAnon of this process while running, in MB."""

    def __init__(self) -> None:
        self.peak = self.now()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    @staticmethod
    def now() -> float:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("RssAnon:"):
                return int(line.split()[1]) / 1024
        return 0.0

    def _sample(self) -> None:
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, self.now())

    def __enter__(self) -> AnonPeak:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.now())


def build(folder: str, files: list[str], buffer_points: int) -> None:
    from pipeline.tiles import build_store

    baseline = AnonPeak.now()
    tracemalloc.start()  # numpy's arrays and Python's objects, without the allocator's slack RSS also shows
    with AnonPeak() as memory:
        started, cpu = time.perf_counter(), time.process_time()
        store = build_store(Path(folder), [Path(f) for f in files], buffer_points=buffer_points)
        seconds, cpu_seconds = time.perf_counter() - started, time.process_time() - cpu
    traced = tracemalloc.get_traced_memory()[1] / 2**20
    print(json.dumps({"points": store.n_points, "seconds": seconds, "cpu_s": cpu_seconds,
                      "tiles": len(store.manifest.tiles), "peak_mb": memory.peak - baseline, "traced_mb": traced}))


def in_memory(files: list[str]) -> None:
    from pipeline.io import read_scans
    from pipeline.walls import merged_cloud

    baseline = AnonPeak.now()
    with AnonPeak() as memory:
        started = time.perf_counter()
        merged_cloud(read_scans([Path(f) for f in files]).scans)
        seconds = time.perf_counter() - started
    print(json.dumps({"seconds": seconds, "peak_mb": memory.peak - baseline}))


def band(folder: str, length_m: float) -> None:
    """A 10 m stretch of the corridor's y = 0 wall, read three times (best kept)."""
    from pipeline.geometry import WallFrame
    from pipeline.tiles import TileStore

    store = TileStore.open(Path(folder))
    corner = np.array([15.0, 0.0, 0.0]) + GEOREFERENCE  # 10 m to its left (u = Z × normal runs toward −x)
    frame = WallFrame.vertical(corner - store.offset, np.array([0.0, 1.0, 0.0]))
    baseline = AnonPeak.now()
    timings = []
    with AnonPeak() as memory:
        for _ in range(3):
            before = store.tiles_read
            started = time.perf_counter()
            points = store.read_band(frame, width=length_m, height=3.0, behind_m=0.15, front_m=0.3)
            timings.append(time.perf_counter() - started)
    print(json.dumps({"points": len(points), "seconds": min(timings), "tiles": store.tiles_read - before,
                      "of_tiles": len(store.manifest.tiles), "peak_mb": memory.peak - baseline}))


if __name__ == "__main__":
    mode, args = sys.argv[1], sys.argv[2:]
    if mode == "build":
        build(args[0], args[2:], int(args[1]))
    elif mode == "memory":
        in_memory(args)
    else:
        band(args[0], float(args[1]))
