"""Scan-vs-BIM by size (issue 15, `pipeline.bim.objects`) with measured boxes: the building's free-standing
objects found in its tile store (as `benchmarks.freestanding`) and its unknown mounted objects found by a full
run of each wall (the library's recognisers, then `pipeline.unknowns`) retrieved from its federated design
furnished with the truth's boxes (`examples.design.furnish`: furniture and proxies), so every designed object
was built where designed, at its size: each should be matched to its own GlobalId; a size mismatch or a miss
is the measurement's error. Free-standing and unknown figures are given apart.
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
from examples.design.furnish import design_box, furnish
from pipeline.bim.federation import read_federation
from pipeline.bim.objects import check_objects
from pipeline.classify.learned import library_classifier
from pipeline.freestanding import on_wall_set
from pipeline.library import Library, load_library
from pipeline.models import UNKNOWN, BuildingTruth, Detection, DetectionsFile, DetectParams, UnknownParams
from pipeline.run import detect_wall
from pipeline.survey import project_walls
from pipeline.tiles import project_store
from pipeline.wallimages import WallSet

SEEDS = (0, 1, 2)


def one_seed(folder: Path, seed: int) -> dict:
    project = _project(folder / f"building-free-{seed}", seed, True)
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    standing = on_wall_set(wall_set, project_store(project).read_box, library, offset=project.offset)
    unknowns = _wall_unknowns(wall_set, library)
    truth_objects = json.loads((project.folder / "truth.json").read_text())["objects"]
    objects = [o for o in truth_objects if o.get("box") or o["type"] == UNKNOWN]
    design_folder = folder / f"design-{seed}"
    write_federated_design(project.folder, design_folder, seed=seed)
    global_ids = furnish(design_folder / "ARCH.ifc", objects, np.eye(4))
    truth = BuildingTruth.model_validate_json((project.folder / "walls_truth.json").read_text())
    walls = built_detections(truth, [], np.eye(4)).walls
    scanned = [w.record.contract() for w in wall_set.images]
    assert not {w["id"] for w in walls} & {w["id"] for w in scanned}  # the unknowns' faces join the truth's walls
    design = read_federation([design_folder / "ARCH.ifc", design_folder / "ELEC.ifc"], load_library())
    started = time.perf_counter()
    report = check_objects(design, DetectionsFile(walls=walls + scanned, detections=standing.detections + unknowns))
    seconds = time.perf_counter() - started
    kind_of = {global_ids[o["id"]]: "unknown" if o["type"] == UNKNOWN else "standing" for o in objects}
    centres = {global_ids[o["id"]]: design_box(o, np.eye(4))[0] for o in objects}
    row: dict = {"seed": seed, "seconds": seconds, "not_found_in_scan": len(report["not_found_in_scan"])}
    for kind, detected in (("standing", standing.detections), ("unknown", unknowns)):
        ids = {d.id for d in detected}
        matched = [r for r in report["matched"] if r["detection"] in ids]
        errors = [float(np.abs(r["size_difference_mm"]).max()) for r in matched]
        row[kind] = {"designed": sum(k == kind for k in kind_of.values()), "detected": len(detected),
                     "matched": len(matched),
                     "to_its_own": sum(_nearest(r["center"], centres, kind_of, kind) == r["global_id"]
                                       for r in matched),
                     "size_mismatched": sum(r["detection"] in ids for r in report["size_mismatched"]),
                     "missing_from_design": sum(r["detection"] in ids for r in report["missing_from_design"]),
                     "median_size_difference_mm": float(np.median(errors)) if errors else None,
                     "max_size_difference_mm": max(errors) if errors else None}
    print(json.dumps(row))
    for kind in ("size_mismatched", "missing_from_design", "not_found_in_scan"):
        for item in report[kind]:
            print(f"  {kind}: {item.get('type', item.get('name'))} {item.get('size_difference_mm', '')}")
    sys.stdout.flush()
    return row


def _nearest(centre: list[float], centres: dict[str, np.ndarray], kind_of: dict[str, str], kind: str) -> str:
    """The furnished element of `kind` whose designed centre is nearest a detection's: its own element."""
    return min((g for g in centres if kind_of[g] == kind), key=lambda g: float(np.linalg.norm(centres[g] - centre)))


def _wall_unknowns(wall_set: WallSet, library: Library) -> list[Detection]:
    """Each wall's unknown objects as `asis detect` finds them: after the library's detections, which claim
    their relief."""
    if not wall_set.images:
        return []
    classifier, _ = library_classifier(library, wall_set.images[0].pixel_size_m)
    found = []
    for image in wall_set.images:
        outcome = detect_wall(image, library=library, params=DetectParams(), classifier=classifier,
                              unknowns=UnknownParams())
        found += [d for d in outcome.detections if d.type == UNKNOWN]
    return found


if __name__ == "__main__":
    out = Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else Path("bench-out")
    chosen = [int(s) for s in sys.argv[sys.argv.index("--seeds") + 1].split(",")] if "--seeds" in sys.argv else SEEDS
    for seed in chosen:
        one_seed(out, seed)
