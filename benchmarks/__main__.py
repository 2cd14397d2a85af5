"""`make bench`: every benchmark, figures printed with their baseline ratios."""

from __future__ import annotations

from pathlib import Path

from benchmarks import ingest, walls

OUT = Path("bench-out")

if __name__ == "__main__":
    ingest.run(OUT)
    walls.rasterisation()
    walls.segmentation(OUT)
