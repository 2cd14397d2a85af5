"""A federated as-designed model of an example building, as a Revit project exports it, for Scan-vs-BIM tests.

Two IFC2X3 files, each its own project: `ARCH.ifc` (metres) with the storeys, the walls drawn on their axes,
the floor and roof slabs, the rooms as spaces and the fire-safety items (extinguishers, call points, signs);
`ELEC.ifc` (feet) with its own storeys at the same elevations, the sockets and switches, and devices the
library lacks (smoke detectors, data outlets, thermostats). Devices sit off their faces as designed devices
do, some deviations from what was built are planted (`examples.design.devices`), and `design_truth.json` says
what a check of the example's scans against the two files should report (`examples.design.truth`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from examples.building.house_truth import WALLS_TRUTH_FILE
from examples.design.building import DesignBuilding, design_building
from examples.design.devices import PlacedDevice, built_intents, place_devices, plant_deviations, unchecked_intents
from examples.design.families import ARCH, ELEC
from examples.design.frame import SiteFrame
from examples.design.revit import ARCHITECTURE, ELECTRICAL, RevitExport, Written
from examples.design.truth import (
    DESIGN_TRUTH_FILE,
    DesignComponentTruth,
    DesignStoreyTruth,
    DesignWallTruth,
    FederatedTruth,
    write_truth,
)
from pipeline import atomic
from pipeline.bim.ifc import write_ifc
from pipeline.models import BuildingTruth, read_json_model

TRUTH_FILE = "truth.json"


def write_federated_design(example: Path, out: Path, *, seed: int = 0, frame: np.ndarray | None = None
                           ) -> FederatedTruth:
    """Write `ARCH.ifc`, `ELEC.ifc` and `design_truth.json` for an example building into `out`.

    Args:
        example: A folder made by `asis example --building` (or holding its `walls_truth.json` and
            `truth.json`); only read.
        out: The folder to write; the three files appear together or not at all (other files are kept).
        seed: Chooses the planted deviations, the distances of devices from their walls' axes, which devices
            have a facing placement and the family types; the same seed gives the same bytes.
        frame: (4, 4) rigid transform from the example's (scan) coordinates to the design's, a rotation about
            Z and a translation in metres; everything written is moved by it. None: identity.

    Returns:
        What a check of the example's scans against the two files should report (also `design_truth.json`).

    Raises:
        ValueError: `frame` is not a rigid transform that keeps Z up.
        AsisError: `walls_truth.json` is missing or invalid; WriteError: `out` cannot be written.
    """
    example = Path(example)
    site = SiteFrame.checked(frame)
    truth = read_json_model(example / WALLS_TRUTH_FILE, BuildingTruth, "building truth file")
    objects = json.loads((example / TRUTH_FILE).read_text(encoding="utf-8"))["objects"]
    building = design_building(truth)
    rng = np.random.default_rng(seed)
    built = built_intents(objects, building)
    designed, extra = plant_deviations(built, building, rng)
    taken = np.array([intent.point for intent in [*built, *designed]])
    designed += unchecked_intents(building, taken, rng)
    return write_design(Path(out), building, place_devices(designed, building, rng), extra, site, seed=seed)


def write_design(out: Path, building: DesignBuilding, devices: Sequence[PlacedDevice], extra: Sequence[str],
                 site: SiteFrame, *, seed: int, also: Mapping[str, str] | None = None) -> FederatedTruth:
    """Write the two discipline files and the design truth of placed `devices` into `out`, with the text files
    `also` (name: content), all at once."""
    key = f"asis design {seed}"
    arch = RevitExport(ARCHITECTURE, building, site, key)
    walls = arch.add_walls(building.walls)
    arch.add_slabs()
    arch.add_spaces()
    elec = RevitExport(ELECTRICAL, building, site, key)
    exports = {ARCH: arch, ELEC: elec}
    written: dict[int, Written] = {}
    for name, export in exports.items():
        mine = [k for k, device in enumerate(devices) if device.family.file == name]
        written.update(zip(mine, export.add_devices([devices[k] for k in mine])))
    truth = FederatedTruth(
        seed=seed, frame=site.matrix.tolist(), length_unit_m={name: e.scale for name, e in exports.items()},
        components=[_component(device, written[k], site) for k, device in enumerate(devices)], extra=list(extra),
        storeys=[_storey(storey.id, site.height(storey.floor_z), exports) for storey in building.storeys],
        walls=[DesignWallTruth(global_id=walls[w.id].global_id, wall=w.id, faces=list(w.faces),
                               thickness_m=w.thickness) for w in building.walls])
    with atomic.atomic_folder(out) as work:
        for name, export in exports.items():
            write_ifc(work / name, export.finish())
        write_truth(work / DESIGN_TRUTH_FILE, truth)
        for file_name, text in (also or {}).items():
            atomic.write_text(work / file_name, text)
    return truth


def _storey(storey_id: str, elevation: float, exports: dict) -> DesignStoreyTruth:
    ids = {name: export.storey_ids()[storey_id] for name, export in exports.items()}
    return DesignStoreyTruth(id=storey_id, elevation_m=elevation, global_ids={n: i[0] for n, i in ids.items()},
                             names={n: i[1] for n, i in ids.items()})


def _component(device: PlacedDevice, written: Written, site: SiteFrame) -> DesignComponentTruth:
    intent, family = device.intent, device.family
    return DesignComponentTruth(
        global_id=written.global_id, file=family.file, status=intent.status, truth_id=intent.truth_id,
        type=family.kind if family.library else None, kind=family.kind, ifc_class=written.ifc_class,
        ifc_type=written.ifc_type, type_name=written.type_name, name=written.name, storey=intent.storey,
        face=intent.face, center=_point(site.point(device.center)), on_face=_point(site.point(intent.point)),
        normal=_point(site.direction(intent.normal)), axis_distance_m=device.axis_distance,
        off_face_m=device.off_face, shift_m=intent.shift_m, facing=device.facing)


def _point(vector: np.ndarray) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in vector)
    return x, y, z
