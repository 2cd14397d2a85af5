"""Generate one terrace in a fresh process and print, as JSON, the seconds and peak memory of its scanning (every
house scanned and written) and of the whole (then `create_project` reads every scan into the project cache)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from benchmarks.ingest_one import status_mb


def main(folder: str, houses: int, step_deg: float) -> None:
    from examples.building import generate_terrace
    from pipeline.progress import Progress

    scanned: dict[str, float] = {}
    started = time.perf_counter()

    def watch(stage: str, _fraction: float) -> None:
        if stage.startswith("reading") and not scanned:  # the first scan read: every house is on disk
            scanned.update(seconds=time.perf_counter() - started, peak_mb=status_mb("VmHWM"))

    project = generate_terrace(Path(folder), houses=houses, seed=0, angular_step_deg=step_deg, progress=Progress(watch))
    print(json.dumps({"houses": houses, "stations": len(project.record.scans),
                      "points": sum(s.points for s in project.record.scans),
                      "scan_seconds": scanned["seconds"], "scan_peak_mb": scanned["peak_mb"],
                      "seconds": time.perf_counter() - started, "peak_mb": status_mb("VmHWM")}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), float(sys.argv[3]))
