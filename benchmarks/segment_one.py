"""Segment one project in a fresh process; print timings and peak memory as JSON."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from benchmarks.ingest_one import status_mb
from pipeline.models import OrthoParams
from pipeline.project import open_project
from pipeline.wallimages import image_walls
from pipeline.walls import segment_walls


def main(folder: str) -> None:
    project = open_project(Path(folder))
    started = time.perf_counter()
    scans = [scan for scan in project.load_scans()]
    for scan in scans:  # page the memory-mapped cache in, so loading is not counted as segmenting
        scan.xyz = scan.xyz.copy()
        scan.rgb = scan.rgb.copy()
    loaded = time.perf_counter()
    segmentation = segment_walls(scans)
    segmented = time.perf_counter()
    image_walls(scans, segmentation, project.offset, OrthoParams())
    imaged = time.perf_counter()
    print(json.dumps({"points": sum(s.n_points for s in scans), "load_s": loaded - started,
                      "segment_s": segmented - loaded, "images_s": imaged - segmented,
                      "walls": len(segmentation.walls), "peak_mb": status_mb("VmHWM")}))


if __name__ == "__main__":
    main(sys.argv[1])
