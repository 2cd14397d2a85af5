"""`design_truth.json`: what a Scan-vs-BIM check of the example's federated design should report.

Written next to `ARCH.ifc` and `ELEC.ifc` by `write_federated_design`: for every design component its file,
the status a check against the scans of the example should give it, the truth object it stands for, and where
it was put (the planted distance from its wall's axis, its facing); the truth objects the design left out
(expected *extra*); the storeys and walls as each file names them; and the scan-to-design `frame`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from examples.design.families import DesignFile
from pipeline import atomic
from pipeline.models import Point, read_json_model

Status = Literal["found", "displaced", "missing", "not_checked"]
DESIGN_TRUTH_FILE = "design_truth.json"
_RECORD = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class DesignComponentTruth(BaseModel):
    """One component of a design file and what a check should make of it."""

    model_config = _RECORD

    global_id: str
    file: DesignFile
    status: Status
    """found: built where designed (within a few mm in the face plane); displaced: built `shift_m` away along
    its face; missing: designed where nothing was built; not_checked: of no library type."""
    truth_id: str | None
    """The `truth.json` object it was built as (found, displaced), else None."""
    type: str | None
    """Its library type, None when the library has none (not_checked)."""
    kind: str
    """The family kind (`examples.design.families.FAMILIES`): its library type, or smoke_detector, data_outlet,
    thermostat."""
    ifc_class: str
    ifc_type: str | None
    """Class of its type object (IfcOutletType, IfcLightFixtureType, …), None when untyped."""
    type_name: str | None
    """Name of its type object, `Family:Type`."""
    name: str
    """The occurrence's Name, `Family:Type:ElementId`."""
    storey: str
    """The truth storey id whose design storey contains it."""
    face: str | None
    """The truth face it is on; None for ceiling-mounted items."""
    center: Point
    """Centre of its body box, design metres."""
    on_face: Point
    """`center` moved along the face normal onto the face plane (the ceiling for ceiling items), design
    metres: where a detection of it would be. For found and displaced components, `frame` · (truth centre +
    `shift_m` along the face, + a few mm)."""
    normal: Point
    """Out of the face into the room (down for ceiling items), design axes."""
    axis_distance_m: float | None
    """Signed distance of `center` from its wall's axis along `normal`, metres (None on a ceiling)."""
    off_face_m: float
    """Signed distance of `center` from the face plane (or ceiling) along `normal`, metres: never 0."""
    shift_m: float | None
    """Along the face from the built object to the design position, metres (0 for found, 0.3–0.8 for
    displaced, None without a built object)."""
    facing: bool
    """Its placement's axes give its facing (local Z along `normal`, X along the face); False: identity axes."""


class DesignStoreyTruth(BaseModel):
    model_config = _RECORD

    id: str
    """The truth storey id."""
    elevation_m: float
    """Design metres."""
    global_ids: dict[DesignFile, str]
    names: dict[DesignFile, str]


class DesignWallTruth(BaseModel):
    model_config = _RECORD

    global_id: str
    """In ARCH.ifc."""
    wall: str
    """The truth wall id."""
    faces: list[str]
    thickness_m: float


class FederatedTruth(BaseModel):
    """The expected outcome of checking the federated design against the example's scans."""

    model_config = _RECORD

    seed: int
    frame: list[list[float]] = Field(min_length=4, max_length=4)
    """4×4, row-major: example (scan) coordinates → design coordinates."""
    length_unit_m: dict[DesignFile, float]
    """Each file's length unit in metres (ARCH 1, ELEC 0.3048)."""
    components: list[DesignComponentTruth]
    extra: list[str]
    """Truth object ids built but left out of the design: a check should report them extra."""
    storeys: list[DesignStoreyTruth]
    walls: list[DesignWallTruth]

    def frame_matrix(self) -> np.ndarray:
        """(4, 4) `frame` as an array."""
        return np.array(self.frame, float)

    def by_status(self, status: Status) -> list[DesignComponentTruth]:
        return [c for c in self.components if c.status == status]


def write_truth(path: Path, truth: FederatedTruth) -> None:
    atomic.write_text(path, truth.model_dump_json(indent=1))


def read_truth(path: Path) -> FederatedTruth:
    """A `design_truth.json` written by `write_federated_design`."""
    return read_json_model(path, FederatedTruth, "design truth file")
