"""Scan-vs-BIM by size (issue 15, `pipeline.bim.objects`) with measured boxes: the building's free-standing
objects found in its tile store (as `benchmarks.freestanding`) retrieved from its federated design furnished
with the truth's boxes (`examples.design.furnish`), so every designed object was built where designed, at its
size: each should be matched to its own GlobalId; a size mismatch or a miss is the measurement's error.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.freestanding import _project
from examples.design import write_federated_design
from examples.design.built import built_detections
from examples.design.furnish import furnish
from pipeline.bim.federation import read_federation
from pipeline.bim.objects import check_objects
from pipeline.freestanding import on_wall_set, store_fetch
from pipeline.library import load_library
from pipeline.models import BuildingTruth, DetectionsFile
from pipeline.survey import project_walls
from pipeline.tiles import project_store

SEEDS = (0, 1, 2)


def one_seed(folder: Path, seed: int) -> dict:
    project = _project(folder / f"building-free-{seed}", seed, True)
    wall_set, _ = project_walls(project)
    standing = on_wall_set(wall_set, store_fetch(project_store(project)), load_library(project.library_folder),
                           offset=project.offset)
    objects = [o for o in json.loads((project.folder / "truth.json").read_text())["objects"] if o.get("box")]
    design_folder = folder / f"design-{seed}"
    write_federated_design(project.folder, design_folder, seed=seed)
    global_ids = furnish(design_folder / "ARCH.ifc", objects, np.eye(4))
    truth = BuildingTruth.model_validate_json((project.folder / "walls_truth.json").read_text())
    walls = built_detections(truth, [], np.eye(4)).walls
    design = read_federation([design_folder / "ARCH.ifc", design_folder / "ELEC.ifc"], load_library())
    started = time.perf_counter()
    report = check_objects(design, DetectionsFile(walls=walls, detections=standing.detections))
    seconds = time.perf_counter() - started
    own = {v: k for k, v in global_ids.items()}
    matched = report["matched"]
    errors = [float(np.abs(row["size_difference_mm"]).max()) for row in matched]
    right = sum(row["global_id"] in own for row in matched)
    row = {"seed": seed, "designed": len(objects), "detected": len(standing.detections), "matched": len(matched),
           "to_its_own": right, "size_mismatched": len(report["size_mismatched"]),
           "missing_from_design": len(report["missing_from_design"]),
           "not_found_in_scan": len(report["not_found_in_scan"]),
           "median_size_difference_mm": float(np.median(errors)) if errors else None,
           "max_size_difference_mm": max(errors) if errors else None, "seconds": seconds}
    print(json.dumps(row))
    for kind in ("size_mismatched", "missing_from_design", "not_found_in_scan"):
        for item in report[kind]:
            print(f"  {kind}: {item.get('type', item.get('name'))} {item.get('size_difference_mm', '')}")
    sys.stdout.flush()
    return row


if __name__ == "__main__":
    out = Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else Path("bench-out")
    chosen = [int(s) for s in sys.argv[sys.argv.index("--seeds") + 1].split(",")] if "--seeds" in sys.argv else SEEDS
    for seed in chosen:
        one_seed(out, seed)
