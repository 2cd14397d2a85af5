"""BIM benchmarks. Targets: IFC export of 1,000 elements in < 5 s; a 500-wall, 5,000-component federated
design (architecture + electrical in feet, Revit-like) read and typed in < 10 s (issue 13)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pipeline.bim.ifc import build_ifc
from pipeline.geometry import WallFrame
from pipeline.library import load_library
from pipeline.models import Detection


def ifc_export(count: int = 1000) -> None:
    walls = [{"id": f"W{k}", "origin": [float(k), 0.0, 0.0], "u": [1.0, 0.0, 0.0], "v": [0, 0, 1],
              "normal": [0.0, -1.0, 0.0], "width": 1.0, "height": 2.7} for k in range(20)]
    kinds = load_library().names
    rng = np.random.default_rng(0)
    detections = []
    for k in range(count):
        wall = k % len(walls)
        u, v = float(rng.uniform(0.1, 0.9)), float(rng.uniform(0.2, 2.0))
        detections.append(Detection(id=f"d-{k}", type=kinds[k % len(kinds)], wall=f"W{wall}",
                                    center=(wall + u, 0.0, v), u=u, v=v, width=0.086, height=0.086, score=0.9,
                                    rho_depth=0.9, alpha=0.5, source="depth", status="confirmed"))
    started = time.perf_counter()
    model = build_ifc(walls, detections, load_library())
    built = time.perf_counter() - started
    print(f"\n== IFC export of {count:,} elements on {len(walls)} walls ==")
    print(f"{built:.2f} s to build ({len(model.by_type('IfcRoot')):,} rooted entities); target < 5 s")


def design_reading(folder, walls: int = 500, components: int = 5000) -> None:
    """Reading an as-designed model of `walls` walls and `components` components (our own, written once)."""
    from pipeline.bim.design import read_design
    from pipeline.bim.ifc import write_ifc

    path = folder / f"design-{walls}-{components}.ifc"
    if not path.is_file():
        rows: list[dict[str, Any]] = [
            {"id": f"W{k}", "origin": [float(k % 25) * 5, float(k // 25) * 5, 0.0], "u": [1.0, 0.0, 0.0],
             "v": [0, 0, 1], "normal": [0.0, -1.0, 0.0], "width": 4.0, "height": 2.7}
            for k in range(walls)
        ]
        kinds = load_library().names
        detections = [Detection(id=f"d-{k}", type=kinds[k % len(kinds)], wall=f"W{k % walls}",
                                center=tuple(WallFrame.from_wall(rows[k % walls]).to_world(
                                    0.3 + 0.35 * (k // walls), 0.3 + 0.2 * (k % 7))), u=0.3, v=0.3,
                                width=0.086, height=0.086, score=0.9, rho_depth=0.9, alpha=0.5, source="depth",
                                status="confirmed") for k in range(components)]
        folder.mkdir(parents=True, exist_ok=True)
        write_ifc(path, build_ifc(rows, detections, load_library(), project_name="bench design"))
    started = time.perf_counter()
    design = read_design(path, load_library())
    elapsed = time.perf_counter() - started
    print(f"\n== reading an as-designed IFC: {len(design.walls)} walls, {len(design.components)} components ==")
    print(f"{elapsed:.1f} s; target < 30 s")


def federation_reading(folder, walls: int = 500, components: int = 5000) -> None:
    """Reading and typing a federated pair of `walls` walls and `components` components (written once)."""
    from examples.design import write_large_federation
    from pipeline.bim.check import check
    from pipeline.bim.federation import read_federation

    out = folder / f"federation-{walls}-{components}"
    if not (out / "ELEC.ifc").is_file():
        write_large_federation(out, walls=walls, components=components)
    started = time.perf_counter()
    design = read_federation([out / "ARCH.ifc", out / "ELEC.ifc"], load_library())
    elapsed = time.perf_counter() - started
    typed = len(design.components) + len(design.not_checked)
    print(f"\n== reading and typing a federated design: {len(design.walls)} walls, {typed:,} components "
          f"({len(design.not_checked):,} not checked) ==")
    print(f"{elapsed:.1f} s; target < 10 s ({elapsed / 10:.2f}× the target)")
    detections = _built(out)
    started = time.perf_counter()
    result = check(design, detections)
    print(f"checked against {len(detections.detections):,} built components in {time.perf_counter() - started:.1f} s: "
          f"{len(result.found):,} found, {len(result.missing)} missing, {len(result.extra)} extra")


def _built(folder):
    """The large federation's built components as confirmed detections, in the design's frame."""
    import json

    from examples.design import built_detections, read_truth
    from pipeline.models import BuildingTruth

    walls = BuildingTruth.model_validate_json((folder / "walls_truth.json").read_text())
    objects = json.loads((folder / "truth.json").read_text())["objects"]
    return built_detections(walls, objects, np.asarray(read_truth(folder / "design_truth.json").frame))
