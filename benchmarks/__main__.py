"""`make bench`: every benchmark, figures printed with their baseline ratios or targets."""

from __future__ import annotations

from pathlib import Path

from benchmarks import (
    align,
    bim,
    building,
    detection,
    distributed,
    finishes,
    floors,
    freestanding,
    fuzz,
    ingest,
    real_models,
    scale,
    serve,
    tiles,
    typing,
    unknowns,
    walls,
)

OUT = Path("bench-out")

if __name__ == "__main__":
    ingest.run(OUT)
    walls.rasterisation()
    walls.segmentation(OUT)
    tiles.run(OUT)
    detection.accuracy(OUT)
    detection.wall_speed(OUT)
    detection.files_to_detections(OUT)
    detection.walls_against_the_floor(OUT)
    distributed.speed_up(OUT)
    building.run(OUT)
    real_models.run()  # the IFC models of ../shared/data, ray-cast from each space
    finishes.run(OUT)  # seeds 0–4 of the same building (0–2 shared with building.run)
    floors.run(OUT)  # the floors of the same buildings (seeds 0–4) and of held-out seeds 5–9
    unknowns.run(OUT)  # corridor seeds 0, 1, 2, 4, 7 (shared with detection.accuracy), building 0 (finishes)
    freestanding.run(OUT)  # the corridor of seeds 0–4
    freestanding.run(OUT, building=True)  # the building of seeds 0–4, in its own folders (truth with boxes)
    typing.run(OUT)
    bim.ifc_export()
    bim.design_reading(OUT)
    bim.federation_reading(OUT)
    align.run(OUT)
    serve.review_app(OUT)  # the default 2 M-point preview
    serve.review_app(OUT, budget=100_000)  # the browser tests' size: software WebGL draws it at a few fps
    serve.decision_latency(OUT)
    fuzz.run(OUT)
    scale.run(OUT)  # a terrace of 2 houses, ~38 M points
    scale.speed_up(OUT)
    scale.run_big()  # ≥ 200 M points, only with ASIS_BENCH_SCALE=1
