"""Writes the example building as a user would receive it: scans, poses, truth, library, then a project."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from examples.building.components import Catalogue, ComponentModel
from examples.building.house import House, make_house
from examples.building.house_scene import build_house_surfaces
from examples.building.house_truth import WALLS_TRUTH_FILE, building_truth, house_truth_objects, render_plan
from examples.building.layout import Layout, make_layout
from examples.building.scanner import StationScan, station_scans
from examples.building.scene import build_surfaces
from examples.building.standing import StandingKind, standing_kinds
from pipeline import atomic
from pipeline.decimate import cached_preview
from pipeline.io.ply import write_ply
from pipeline.io.poses import POSES_FILE
from pipeline.progress import Progress
from pipeline.project import Project, create_project, open_project, save_project

TEMPLATE_MM_PER_PX = 5.0
GEOREFERENCE = np.array([512000.0, 5403000.0, 300.0])
"""A UTM-like position, to exercise large coordinates (`--georeference`)."""
BUILDING_STEP_DEG = 0.3
"""The building's default scanner resolution: ~20 M points over its ~30 stations."""


def generate_example(
    folder: Path,
    *,
    seed: int = 0,
    angular_step_deg: float = 0.12,
    stations: int = 3,
    georeference: bool = False,
    preview_budget: int = 0,
    progress: Progress | None = None,
) -> Project:
    """Generate the corridor of `seed` into `folder` and make it a project. Deterministic for a seed.

    The example is written into a temporary sibling folder and moved into `folder` once complete, so a
    failure (a full disk, Ctrl-C) leaves `folder` as it was and a rerun starts afresh.

    Args:
        folder: Where the project goes: a new or empty folder.
        seed: Chooses the layout, the components and the scanner noise.
        angular_step_deg: The scanner's angular resolution, degrees (0.12 gives ~3.7 M points per station).
        stations: Scanner stations along the corridor.
        georeference: Place the building at `GEOREFERENCE` (large coordinates).
        preview_budget: Points of the review app's preview to compute and cache now (0: none), so the first
            `asis serve` starts warm.
        progress: Told of the scanning, writing and reading stages.

    Returns:
        The project in `folder`.
    """
    def write(work: Path) -> Project:
        return _write_example(work, seed, angular_step_deg, stations, georeference, progress)

    return generate_atomically(Path(folder), write, preview_budget)


def generate_building(
    folder: Path,
    *,
    seed: int = 0,
    angular_step_deg: float = BUILDING_STEP_DEG,
    georeference: bool = False,
    preview_budget: int = 0,
    progress: Progress | None = None,
) -> Project:
    """Generate the two-storey building of `seed` into `folder` and make it a project. Deterministic for a seed.

    Besides the scans, poses and library of the corridor, the folder holds `truth.json` (components with their
    face, storey and room), `walls_truth.json` (`pipeline.models.BuildingTruth`) and `plan.png`. Written like
    `generate_example`: complete or not at all.

    Args:
        folder: Where the project goes: a new or empty folder.
        seed: Chooses the plan, the furnishing, the components, the stations and the scanner noise.
        angular_step_deg: The scanner's angular resolution, degrees (0.3 gives ~20 M points over ~30 stations,
            2.0 a few hundred thousand).
        georeference: Place the building at `GEOREFERENCE` (large coordinates).
        preview_budget: Points of the review app's preview to compute and cache now (0: none).
        progress: Told of the scanning, writing and reading stages.

    Returns:
        The project in `folder`.
    """
    def write(work: Path) -> Project:
        return _write_building(work, seed, angular_step_deg, georeference, progress)

    return generate_atomically(Path(folder), write, preview_budget)


def generate_atomically(folder: Path, write: Callable[[Path], Project], preview_budget: int) -> Project:
    """Run `write` into a temporary sibling of `folder`, name the project after `folder`, move it in place."""
    with atomic.atomic_folder(folder) as work:
        project = write(work)
        project.record = project.record.model_copy(update={"name": folder.resolve().name})
        save_project(project)
        if preview_budget > 0:
            cached_preview(project, project.load_scans(), preview_budget)
    return open_project(folder)


def _write_example(folder: Path, seed: int, angular_step_deg: float, stations: int, georeference: bool,
                   progress: Progress | None) -> Project:
    layout = make_layout(seed, stations)
    shift = GEOREFERENCE if georeference else np.zeros(3)
    scans = station_scans(layout, build_surfaces(layout, seed), seed, angular_step_deg)
    poses = write_scans(folder / "scans", scans, len(layout.stations), shift, progress=progress)
    atomic.write_text(folder / "truth.json", json.dumps(truth_objects(layout, shift), indent=1))
    atomic.write_text(folder / "truth_walls.json", json.dumps(truth_walls(layout, shift), indent=1))
    return make_project(folder, poses, Catalogue(seed).library, progress)


def _write_building(folder: Path, seed: int, angular_step_deg: float, georeference: bool,
                    progress: Progress | None) -> Project:
    house = make_house(seed)
    shift = GEOREFERENCE if georeference else np.zeros(3)
    poses = scan_house(folder / "scans", house, seed, angular_step_deg, shift, progress=progress)
    atomic.write_text(folder / "truth.json", json.dumps(house_truth_objects(house, shift), indent=1))
    atomic.write_text(folder / WALLS_TRUTH_FILE, building_truth(house, shift).model_dump_json(indent=1))
    ok, png = cv2.imencode(".png", render_plan(house))
    assert ok
    atomic.write_bytes(folder / "plan.png", png.tobytes())
    return make_project(folder, poses, Catalogue(seed).library, progress)


def scan_house(scan_folder: Path, house: House, seed: int, angular_step_deg: float, shift: np.ndarray, *,
               name_prefix: str = "", stage: str = "scanning", progress: Progress | None = None) -> dict[str, dict]:
    """Scan `house` from its stations into `scan_folder` (`write_scans`), ray-casting its surfaces alone."""
    scans = station_scans(house, build_house_surfaces(house), seed, angular_step_deg)
    return write_scans(scan_folder, scans, len(house.stations), shift, name_prefix=name_prefix, stage=stage,
                       progress=progress)


def write_scans(scan_folder: Path, scans: Iterable[StationScan], count: int, shift: np.ndarray, *,
                name_prefix: str = "", stage: str = "scanning", progress: Progress | None = None) -> dict[str, dict]:
    """Write each station's points as it is scanned, so one station's points are held at a time.

    Args:
        scan_folder: Where `{name_prefix}station_K.ply` (scanner frame) go, K from 1.
        scans: The stations' scans, in order.
        count: How many `scans` yields, for `progress`.
        shift: Added to the poses (world metres), e.g. `GEOREFERENCE`.
        name_prefix: Starts each file name, so several buildings' scans share a folder.
        stage: The stage `progress` hears after each station.
        progress: Told of each station written.

    Returns:
        The `poses.json` entries of the scans written, by file name (see `make_project`).
    """
    scan_folder.mkdir(parents=True, exist_ok=True)
    poses = {}
    for k, scan in enumerate(scans):
        name = f"{name_prefix}station_{k + 1}.ply"
        write_ply(scan_folder / name, scan.points, scan.colours)
        pose = scan.pose.copy()
        pose[:3, 3] += shift
        poses[name] = {"pose": pose.tolist(), "origin": (scan.position + shift).tolist()}
        if progress is not None:
            progress.update(stage, (k + 1) / count)
    return poses


def make_project(folder: Path, poses: dict[str, dict], library: tuple[ComponentModel, ...],
                 progress: Progress | None) -> Project:
    """Write `scans/poses.json` and the `library`, then read the scans of `poses` into a project in `folder`."""
    scan_folder = folder / "scans"
    atomic.write_text(scan_folder / POSES_FILE, json.dumps({"scans": poses}, indent=1))
    write_library(folder / "library", library, standing=standing_kinds())
    project, _ = create_project(folder, [scan_folder / name for name in poses], library=folder / "library",
                                progress=progress)
    return project


def truth_objects(layout: Layout, shift: np.ndarray) -> dict:
    """The truth file (DESIGN.md §4.5): every library component, centred on its wall plane, then the protruding
    distractors as `unknown` objects (numbered after the components, so their ids stay those of before)."""
    items = [item for item in layout.items if item.model.in_library]
    items += [item for item in layout.items if item.model.unknown]
    objects = [item.truth(k + 1, layout.wall(item.wall), shift) for k, item in enumerate(items)]
    return {"objects": objects + [thing.truth(k + 1, shift) for k, thing in enumerate(layout.standing)]}


def truth_walls(layout: Layout, shift: np.ndarray) -> dict:
    """The true wall frames and openings, for measuring wall segmentation (not a contract file)."""
    return {"walls": [{
        "id": w.id, "origin": (w.origin + shift).tolist(), "u": w.u.tolist(), "v": [0.0, 0.0, 1.0],
        "normal": w.normal.tolist(), "width": w.width, "height": w.height,
        "openings": [{"kind": o.kind, "u0": o.u0, "v0": o.v0, "u1": o.u1, "v1": o.v1}
                     for o in layout.openings[w.id]],
    } for w in layout.walls]}


def _area_rendered(render, size_mm: tuple[float, float, float]) -> np.ndarray:
    """Render at 1 mm/px and average down to the template scale, as a scanner averages points per pixel."""
    fine = render(1.0)
    size = (round(size_mm[0] / TEMPLATE_MM_PER_PX), round(size_mm[1] / TEMPLATE_MM_PER_PX))
    return cv2.resize(fine, size, interpolation=cv2.INTER_AREA)


def write_library(folder: Path, models: tuple[ComponentModel, ...], *, standing: Sequence[StandingKind] = ()
                  ) -> None:
    """An object library (DESIGN.md §4.3) rendered from `models` (the catalogue's, not the installed ones), and
    the free-standing kinds `standing` (`standing_kinds()`; the bundled library has none)."""
    entries = []
    for model in models:
        entry: dict[str, Any] = {
            "name": model.name, "ifc_class": model.ifc_class, "predefined_type": model.predefined_type,
            "size_mm": list(model.size_mm), "mm_per_px": TEMPLATE_MM_PER_PX, "colour": f"{model.name}_colour.png"}
        colour = _area_rendered(model.colour, model.size_mm)
        ok, png = cv2.imencode(".png", cv2.cvtColor(colour, cv2.COLOR_RGB2BGR))
        assert ok
        atomic.write_bytes(folder / entry["colour"], png.tobytes())
        if model.depth_in_library:
            entry["depth"] = f"{model.name}_depth.npy"
            atomic.save_npy(folder / entry["depth"], _area_rendered(model.depth, model.size_mm).astype(np.float32))
        entries.append(entry)
    entries += [_standing_entry(folder, *kind) for kind in standing]
    atomic.write_text(folder / "library.json", json.dumps({"objects": entries}, indent=1))


STANDING_MM_PER_PX = 10.0
"""Free-standing objects are recognised by size and colour: their views need no detail."""


def _standing_entry(folder: Path, name: str, size: tuple[float, float, float], colour: tuple[float, float, float],
                    ifc_class: str, predefined_type: str) -> dict[str, Any]:
    """A free-standing library entry with its front and side views, flat in the object's colour."""
    width, height, depth = (s * 1000 for s in size)
    entry: dict[str, Any] = {"name": name, "ifc_class": ifc_class, "predefined_type": predefined_type,
                             "size_mm": [round(width), round(height), round(depth)], "mm_per_px": STANDING_MM_PER_PX,
                             "free_standing": True, "colour": f"{name}_front.png", "views": [f"{name}_side.png"]}
    for image_name, across in ((entry["colour"], width), (entry["views"][0], depth)):
        shape = (max(2, round(height / STANDING_MM_PER_PX)), max(2, round(across / STANDING_MM_PER_PX)), 3)
        view = np.broadcast_to(np.array(colour[::-1], np.uint8), shape)  # BGR for OpenCV
        ok, png = cv2.imencode(".png", np.ascontiguousarray(view))
        assert ok
        atomic.write_bytes(folder / image_name, png.tobytes())
    return entry
