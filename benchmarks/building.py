"""Whole building (issue 11): the generated two-storey building of several seeds, from its scans to detections as
`asis detect PROJECT` runs it (tile store, storeys, rooms, faces, orthoimages, detection), its faces and its
components scored against the building's truth.

Targets: every wall face ≥ 1 m wide within 0.5° / 5 mm / 3 cm with its storey and room right, no spurious face;
component recall as on a single room (≥ 0.9). The issue's baseline, a real house run before the
building segmentation: 0 of 44 faces, 3 of 59 components.

`walls s` is segmentation and orthoimages from a cold wall cache (the tile store is built on a seed's first run and
reused after); `peak MB` is this process's peak so far (it includes generating the buildings), an upper bound.
"""

from __future__ import annotations

import json
import resource
import shutil
import time
from pathlib import Path

from examples.building.write import generate_building
from pipeline import atomic
from pipeline.decimate import DEFAULT_POINT_BUDGET
from pipeline.evaluate import TruthFile, evaluate
from pipeline.evaluate_faces import evaluate_faces
from pipeline.library import load_library
from pipeline.models import BuildingTruth, DetectParams
from pipeline.project import is_project, open_project
from pipeline.run import detect
from pipeline.survey import project_walls
from pipeline.tiles import project_store

SEEDS = (0, 1, 2)
FACE_TARGET = 1.0
"""Every face ≥ 1 m wide (the issue asks for all of them)."""
COMPONENT_TARGET = 0.9


def run(out: Path, *, seeds: tuple[int, ...] = SEEDS) -> None:
    """Each seed's building, generated once into `out`; walls from a cold cache, then detection, then scores."""
    print("\n== building: storeys, rooms, faces and components of the generated building ==")
    print(f"{'seed':>4} {'points':>11} {'faces':>11} {'spurious':>8} {'plane mm':>8} {'components':>12} "
          f"{'typed P':>7} {'walls s':>7} {'detect s':>8} {'peak MB':>7}")
    totals = {"faces": 0, "faces_right": 0, "spurious": 0, "objects": 0, "found": 0}
    rows = []
    for seed in seeds:
        row = _one(out / f"building-{seed}", seed)
        rows.append(row)
        faces, components = row["faces"], row["components"]["overall"]
        totals["faces"] += faces["required"]
        totals["faces_right"] += faces["with_storey_and_room"]
        totals["spurious"] += faces["spurious"]
        totals["objects"] += components["tp"] + components["fn"]
        totals["found"] += components["tp"]
        print(f"{seed:>4} {row['points']:>11,} {faces['with_storey_and_room']:>4} of {faces['required']:<4} "
              f"{faces['spurious']:>8} {faces['median_plane_mm'] or 0:>8.2f} "
              f"{components['tp']:>4} of {components['tp'] + components['fn']:<5} {components['precision']:>7.2f} "
              f"{row['walls_s']:>7.1f} {row['detect_s']:>8.1f} {row['peak_mb']:>7.0f}")
        if faces["missed"] or faces["outside_tolerance"] or faces["wrong_place"]:
            print(f"      missed {faces['missed']}, outside tolerance {faces['outside_tolerance']}, "
                  f"wrong storey/room {faces['wrong_place']}")
    face_recall = totals["faces_right"] / totals["faces"]
    recall = totals["found"] / totals["objects"]
    print(f"faces right with storey and room: {totals['faces_right']} of {totals['faces']} = {face_recall:.3f} "
          f"(target ≥ {FACE_TARGET}: {'met' if face_recall >= FACE_TARGET else 'NOT met'}); "
          f"{totals['spurious']} spurious (target 0: {'met' if totals['spurious'] == 0 else 'NOT met'})")
    print(f"components typed right: {totals['found']} of {totals['objects']} = {recall:.3f} (target ≥ "
          f"{COMPONENT_TARGET}: {'met' if recall >= COMPONENT_TARGET else 'NOT met'}); baseline on a real house "
          f"0 of 44 faces, 3 of 59 components")
    (out / "building.json").write_text(json.dumps(rows, indent=1))
    review_app_opening(out / f"building-{seeds[0]}")


def review_app_opening(folder: Path) -> None:
    """`asis serve` on a building's project until it serves, with its preview computed (cold) and cached (warm)."""
    from benchmarks.serve import free_port, rss_mb, serve_process

    shutil.rmtree(folder / "cache" / "preview", ignore_errors=True)
    for start in ("cold", "warm"):
        started = time.perf_counter()
        server = serve_process(folder, free_port(), DEFAULT_POINT_BUDGET)
        try:
            ready = time.perf_counter() - started
            print(f"review app on the building ({start}): serving after {ready:.1f} s (target ≤ 10 s: "
                  f"{'met' if ready <= 10 else 'NOT met'}), {rss_mb(server.pid):.0f} MB RSS")
        finally:
            server.terminate()
            server.wait(timeout=30)


def _one(folder: Path, seed: int) -> dict:
    project = open_project(folder) if is_project(folder) else generate_building(folder, seed=seed)
    started = time.perf_counter()
    wall_set, _ = project_walls(project, force=True)
    walls_s = time.perf_counter() - started
    library = load_library(project.library_folder)
    params = DetectParams()
    started = time.perf_counter()
    document = detect(wall_set, library, params=params, tiles=project_store(project)).document(params, library)
    detect_s = time.perf_counter() - started
    atomic.write_text(folder / "detections.json", document.model_dump_json(indent=1))  # what the review app opens
    truth_faces = BuildingTruth.model_validate_json((folder / "walls_truth.json").read_text()).faces
    faces = evaluate_faces(document.walls, [f.model_dump() for f in truth_faces]).summary()
    truth = TruthFile.model_validate_json((folder / "truth.json").read_text())
    components = evaluate(document, truth, known_types=set(library.names)).summary()
    return {"seed": seed, "points": sum(s.points for s in project.record.scans), "faces": faces,
            "components": {"overall": components["overall"], "per_type": components["per_type"]},
            "walls_s": walls_s, "detect_s": detect_s,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


if __name__ == "__main__":
    run(Path("bench-out"))
