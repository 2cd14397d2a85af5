"""Alignment benchmark (issue 13 item 4): the scans of the example building (seed 0), ~10 M points sampled at
scan-like density on its faces, floors and ceilings with furniture, shadows and 2 mm noise, in their own frame,
aligned to its design (an IFC of its walls and slabs) placed in a site frame kilometres away at an odd yaw.

Targets: < 30 s for 10 M points (reading the design apart); the planted transform recovered within 0.05° and
5 mm, RMS plane residual ≤ 5 mm.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from examples.building.plan import make_plan
from pipeline.bim.align import align_to_design
from pipeline.bim.surfaces import read_design_surfaces
from tests.pipeline.bim.planted_design import plan_walls, scan_points, site_frame, write_design

PLANTED = site_frame(-52.3, (2718.28, -3141.59, 57.7))
TARGET_S = 30.0
"""For 10 M points."""


def run(out: Path, *, points: int = 11_500_000) -> None:
    """`points` are sampled before the shadows are cut (~15 % of them), leaving ~10 M."""
    plan = make_plan(0)
    design = out / "align-design-0.ifc"
    if not design.is_file():
        out.mkdir(parents=True, exist_ok=True)
        write_design(design, plan, PLANTED)
    started = time.perf_counter()
    surfaces = read_design_surfaces([design])
    read_s = time.perf_counter() - started
    rng = np.random.default_rng(0)
    walls = plan_walls(plan)
    for wall in walls:  # as segmented: planes off by ~1.5 mm
        wall["origin"] = (np.asarray(wall["origin"]) + np.asarray(wall["normal"]) * rng.normal(0, 0.0015)).tolist()
    cloud = scan_points(plan, points=points, furniture=60, holes=40, seed=0)
    started = time.perf_counter()
    alignment = align_to_design(walls, cloud, surfaces)
    align_s = time.perf_counter() - started
    difference = alignment.matrix @ np.linalg.inv(PLANTED)
    yaw_error = abs(float(np.degrees(np.arctan2(difference[1, 0], difference[0, 0]))))
    centre = np.append(cloud.mean(axis=0), 1.0)
    shift_error_mm = float(np.linalg.norm((alignment.matrix - PLANTED) @ centre)) * 1000
    per_10m = align_s * 10_000_000 / len(cloud)
    print(f"\n== alignment of scans to an as-designed IFC: {len(cloud):,} points, {len(walls)} walls, "
          f"{len(surfaces.faces)} design faces ==")
    print(f"read design {read_s:.1f} s; align {align_s:.1f} s ({per_10m:.1f} s per 10 M points: "
          f"{per_10m / TARGET_S:.2f}× the {TARGET_S:.0f} s target)")
    print(f"yaw error {yaw_error:.4f}° (target ≤ 0.05°), translation error {shift_error_mm:.2f} mm at the scans' "
          f"centre (target ≤ 5 mm); RMS plane residual {alignment.rms_mm or 0:.2f} mm (target ≤ 5 mm), angle "
          f"residual {alignment.angle_deg or 0:.4f}°; overlap {100 * alignment.overlap:.1f} %; "
          f"{alignment.correspondences:,} ICP correspondences, point RMS {alignment.point_rms_mm or 0:.2f} mm")


if __name__ == "__main__":
    run(Path("bench-out"))
