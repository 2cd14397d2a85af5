"""Pydantic records shared by the pipeline, the CLI and the app; each field documents its units.

Every record refuses NaN and infinity, and each parameter carries the range the stage needs (a pixel size of
0 would divide by zero, a negative band would select nothing), so a document read with `read_json_model` is
either valid or one line `FILE: field.path: problem`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
import pydantic_core
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainSerializer,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
    with_config,
)
from pydantic_core import PydanticCustomError
from typing_extensions import NotRequired, TypedDict

from pipeline.errors import AsisError, describe, os_cause
from pipeline.finishes.classes import Finish, FloorFinish
from pipeline.finishes.record import FloorFinishes, WallFinishes

PROJECT_SCHEMA_VERSION: Literal[1] = 1
MAX_DOCUMENT_BYTES = 64 * 2**20
"""JSON documents larger than this are refused before they are read (a detections file of 100,000
detections is ~40 MB)."""

Metres = Annotated[float, Field(allow_inf_nan=False, ge=-1e8, le=1e8)]
"""A coordinate in world metres: finite, within Earth-sized bounds (georeferenced frames reach ~10^7 m)."""
Point = tuple[Metres, Metres, Metres]
Length = Annotated[float, Field(allow_inf_nan=False, ge=0, le=1e4)]
"""A non-negative extent in metres (a detection, an object's size)."""
WallLength = Annotated[float, Field(allow_inf_nan=False, gt=0, le=1e4)]
"""A wall's width or height, metres: a wall of no extent divides by zero in every picture and export."""
FRAME_TOLERANCE = 1e-3
"""How far a wall frame's axes may be from unit length and from perpendicular (rounded JSON is fine)."""


def unit_problem(vector: Sequence[float]) -> str | None:
    """Why `vector` is not a unit vector within FRAME_TOLERANCE, or None."""
    length = float(np.linalg.norm(np.asarray(vector, float)))
    return None if abs(length - 1) <= FRAME_TOLERANCE else f"must be a unit vector (its length is {length:.4g})"


def frame_problem(axes: Mapping[str, Sequence[float]]) -> str | None:
    """Why the named axes (u, normal, v) are not unit and mutually perpendicular, or None."""
    for name, vector in axes.items():
        if (problem := unit_problem(vector)) is not None:
            return f"{name} {problem}"
    names = list(axes)
    for k, first in enumerate(names):
        for second in names[k + 1:]:
            cosine = float(np.dot(np.asarray(axes[first], float), np.asarray(axes[second], float)))
            if abs(cosine) > FRAME_TOLERANCE:
                return f"{first} and {second} must be perpendicular (their dot product is {cosine:.4g})"
    return None


def _unit(vector: tuple[float, float, float]) -> tuple[float, float, float]:
    if (problem := unit_problem(vector)) is not None:
        raise PydanticCustomError("unit_vector", problem)
    return vector


UnitPoint = Annotated[Point, AfterValidator(_unit)]
"""A direction (a normal): three finite numbers of length 1 within FRAME_TOLERANCE."""
def _floats(values: Sequence[float]) -> list[float]:
    return [float(value) for value in values]


Vector = Annotated[list[Metres], Field(min_length=3, max_length=3), PlainSerializer(_floats)]
"""Three finite numbers, kept as the list the JSON holds (walls travel as dicts, DESIGN.md §4.4); written
from a list or a tuple alike (wall dicts made by `WallRecord.contract` hold tuples)."""
_RECORD = ConfigDict(extra="forbid", allow_inf_nan=False)
_PARAMETERS = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ScanRecord(BaseModel):
    """One scan of a project, as read at `asis init`."""

    model_config = _RECORD

    name: str = Field(min_length=1)
    """Unique within the project: file name, `#k` for the k-th scan of a multi-scan E57."""
    path: str = Field(min_length=1)
    """Source file, relative to the project folder when inside it, else absolute."""
    index_in_file: int = Field(default=0, ge=0)
    points: int = Field(ge=0)
    """Points kept (after dropping non-finite ones)."""
    has_colour: bool
    origin: Point | None = None
    """Scanner position, world metres."""
    dropped_nonfinite: int = Field(default=0, ge=0)
    warnings: list[str] = Field(default_factory=list)
    source_size: int = Field(ge=0)
    """Bytes of the source file when read: the cache is rebuilt when it changes."""
    source_mtime_ns: int


class WallParams(BaseModel):
    """Structural segmentation (DESIGN.md §3.1): RANSAC on a subsample, least-squares refit on all inliers."""

    model_config = _PARAMETERS

    sample_points: int = Field(default=200_000, ge=1000, le=100_000_000)
    """Subsample size for normals and RANSAC."""
    ransac_distance_m: float = Field(default=0.02, gt=0, le=1.0)
    ransac_iterations: int = Field(default=1000, ge=1, le=1_000_000)
    max_tilt_deg: float = Field(default=5.0, ge=0, le=90)
    """Planes further than this from vertical are not walls."""
    min_width_m: float = Field(default=1.0, gt=0, le=1000)
    """Shorter vertical planes (doors, cabinets, radiators) are not walls."""
    min_inlier_fraction: float = Field(default=0.002, ge=0, le=1)
    """Planes with fewer of the sampled points than this are clutter."""
    merge_angle_deg: float = Field(default=2.0, ge=0, le=90)
    merge_offset_m: float = Field(default=0.03, ge=0, le=10)
    """Coplanar pieces closer than this along the normal are one wall."""
    max_gap_m: float = Field(default=2.5, gt=0, le=1000)
    """A wall plane with a longer gap without points is two walls."""
    ceiling_reach_m: float = Field(default=0.4, ge=0, le=100)
    """A wall reaches to within this of the ceiling; furniture and doors do not."""
    min_coverage: float = Field(default=0.5, ge=0, le=1)
    """Share of the 10 cm cells over a wall's span that must hold points (doors, shadows leave gaps)."""
    seed: int = Field(default=0, ge=0, le=2**32 - 1)


class BuildingParams(BaseModel):
    """Storeys, rooms and wall faces of a whole building (`pipeline.building`); the faces' planes use `walls`."""

    model_config = _PARAMETERS

    walls: WallParams = Field(default_factory=WallParams)
    plan_points: int = Field(default=8_000_000, ge=1000, le=100_000_000)
    """Subsample of the cloud for floors, ceilings and plans (faces are refitted on all points): the tile store's
    overview (a point per 5 cm voxel) whole, up to this many. Thinner than the overview, faces are lost: on a
    terrace of 11 houses 2 M of its 6.2 M overview points found 357 of its 672 faces, the whole overview 598."""
    station_radius_m: float = Field(default=2.0, gt=0, le=100)
    """A station's floor and ceiling are the surfaces it saw within this distance (plan) of itself."""
    floor_depth_m: tuple[float, float] = (0.5, 2.5)
    """A station's floor lies this far below it (metres, nearest to farthest)."""
    split_level_m: float = Field(default=0.5, gt=0, le=100)
    """Station floors further apart than this in height are on different levels."""
    min_storey_area_m2: float = Field(default=6.0, ge=0, le=1e6)
    """A level with less open floor than this around its stations (a stair landing) joins the storey below."""
    cell_m: float = Field(default=0.05, ge=0.01, le=1.0)
    """Plan raster cell."""
    top_band_m: float = Field(default=0.5, gt=0, le=10)
    """Walls are told from furniture in this band below the ceiling: walls and door heads reach it."""
    face_top_m: float = Field(default=0.2, gt=0.05, le=10)
    """A face has points within this of its room's ceiling over most of its width: a cupboard's front does not."""
    face_coverage: float = Field(default=0.3, ge=0, le=1)
    """...and points in this share of its 10 cm cells: less than a single room's wall needs (`walls.min_coverage`),
    since a stairwell's wall is seen only above the void and its railing, and furniture is no face anyway (it
    stands on the room's floor, inside the ring)."""
    door_head_m: float = Field(default=2.1, gt=0, le=10)
    """The band starts no lower than this above the floor, so door heads close the rooms' outlines."""
    door_max_m: float = Field(default=1.2, gt=0, le=10)
    """Where free space narrower than this joins two stations' spaces (a door without head), they are two rooms."""
    ring_m: float = Field(default=0.15, gt=0, le=2)
    """A room's wall faces are the points this far outside its free floor."""
    min_room_area_m2: float = Field(default=2.0, ge=0, le=1e6)
    """A closed space without a station is a room when it is at least this large."""
    thickness_m: tuple[float, float] = (0.05, 0.5)
    """Opposite faces of two rooms this far apart are the two sides of one wall."""
    min_overlap_m: float = Field(default=0.3, ge=0, le=100)
    """...and overlapping this much along their length."""


class OrthoParams(BaseModel):
    """Rasterisation of each wall into the RGB-D orthoimage J_CD (DESIGN.md §3.2–3.4)."""

    model_config = _PARAMETERS

    pixel_size_m: float = Field(default=0.005, ge=0.001, le=0.1)
    """Finer than 1 mm makes a 10 m wall a 300-megapixel image; coarser than 10 cm loses every component."""
    band_behind_m: float = Field(default=0.15, ge=0, le=2)
    """Points this far behind the plane are kept: recessed doors, window reveals."""
    band_front_m: float = Field(default=0.30, gt=0, le=2)
    """Points this far in front are kept: protruding objects."""
    front_layer_m: float = Field(default=0.012, gt=0, le=0.5)
    """Points within this of a pixel's front-most point form its front layer."""
    pinhole_px: int = Field(default=2, ge=0, le=20)
    """Holes up to this radius inside observed surface are filled."""
    spike_mm: float = Field(default=15.0, gt=0, le=1000)
    """Single-pixel depth spikes beyond this from their 3×3 median are outliers and replaced."""
    opening_min_m: float = Field(default=0.4, gt=0, le=10)
    """Smallest side of a door or window."""
    illumination_scale_m: float = Field(default=0.3, gt=0, le=10)
    """Light varies more slowly than this across a wall; colour variation faster than it is kept."""


class OpeningRecord(BaseModel):
    """A door or window, as a rectangle in its wall's frame (metres)."""

    model_config = _RECORD

    kind: Literal["door", "window"]
    u0: Metres
    v0: Metres
    u1: Metres
    v1: Metres


class WallRecord(BaseModel):
    """One wall: its frame (DESIGN.md §3, §4.4) in world metres, and how well the scans support it."""

    model_config = _RECORD

    id: str = Field(min_length=1)
    origin: Point
    """Bottom-left corner seen from the room."""
    u: Point
    """Horizontal, to the right seen from the room."""
    v: Point = (0.0, 0.0, 1.0)
    normal: Point
    """Into the room: u × v = normal."""
    width: WallLength
    height: WallLength
    inliers: int = Field(default=0, ge=0)
    """Points of all scans on the plane."""
    rms_mm: float = Field(default=0.0, ge=0)
    """Residual of the plane fit."""
    openings: list[OpeningRecord] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)
    storey: str | None = None
    """Id of the storey the face belongs to (`pipeline.building`), None for a single-room segmentation."""
    room: str | None = None
    """Id of the room the face is seen from."""
    building: str | None = None
    """Id of the building the storey is in, when the survey holds several (a terrace, a campus)."""
    thickness: Length | None = None
    """Metres, when the other face of the same wall was seen (a partition seen from both rooms)."""
    partner: str | None = None
    """Id of that other face."""

    @model_validator(mode="after")
    def _orthonormal(self) -> WallRecord:
        """A cached wall's frame is as sound as a detections file's (see `check_wall_frame`)."""
        if (problem := frame_problem({"u": self.u, "normal": self.normal, "v": self.v})) is not None:
            raise PydanticCustomError("wall_frame", problem)  # a cache's reader names the wall by its id
        return self

    def contract(self) -> dict:
        """The wall as listed in a detections file (DESIGN.md §4.4)."""
        wall = self.model_dump(include={"id", "origin", "u", "v", "normal", "width", "height"})
        wall.update({key: value for key in ("storey", "room", "building", "thickness", "partner")
                     if (value := getattr(self, key)) is not None})
        return wall


class ProjectAlignment(BaseModel):
    """Where the scans sit in the design's coordinates (`asis align`): applied to every scan as it is read, so
    every output of the project is in the design's frame."""

    model_config = _RECORD

    matrix: list[list[float]]
    """4 × 4 row-major rigid transform, scans' registration frame → design frame (metres)."""
    designs: list[str] = Field(default_factory=list)
    """The design files it was estimated against: paths relative to the project folder, or absolute."""
    method: Literal["walls", "pairs", "given"] = "walls"
    """From wall planes and ICP, from point pairs (`--pairs`), or a transform the user gave (`--transform`)."""
    rms_mm: float | None = Field(default=None, ge=0)
    """Plane residual of the scanned walls against the design's, mm."""

    @field_validator("matrix")
    @classmethod
    def _rigid(cls, matrix: list[list[float]]) -> list[list[float]]:
        array = np.asarray(matrix, np.float64)
        if array.shape != (4, 4) or not np.isfinite(array).all():
            raise ValueError("matrix must be 4 × 4 finite numbers")
        rotation = array[:3, :3]
        if not (np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) and np.linalg.det(rotation) > 0
                and np.allclose(array[3], [0, 0, 0, 1])):
            raise ValueError("matrix must be a rigid transform (a rotation, last row 0 0 0 1)")
        return matrix


class ProjectFile(BaseModel):
    """`project.json`: what a project is made of. Everything derived lives in `cache/`."""

    model_config = _RECORD

    schema_version: Literal[1] = PROJECT_SCHEMA_VERSION
    name: str
    offset: Point
    """World offset, metres: world = local + offset. Local coordinates are float32."""
    scans: list[ScanRecord]
    library: str | None = None
    """Object library folder (DESIGN.md §4.3), relative to the project folder when inside it."""
    walls: WallParams = Field(default_factory=WallParams)
    """Segmentation parameters; edit to tune, outputs record the ones they were made with."""
    ortho: OrthoParams = Field(default_factory=OrthoParams)
    alignment: ProjectAlignment | None = None
    """The scans' place in the design's coordinates, once aligned; the world frame is then the design's."""


ComponentMm = Annotated[float, Field(gt=0, le=5000)]


class LibraryEntry(BaseModel):
    """One object of a library folder's `library.json` (DESIGN.md §4.3)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: str = Field(min_length=1, max_length=200)
    ifc_class: str = "IfcBuildingElementProxy"
    predefined_type: str = "USERDEFINED"
    size_mm: tuple[ComponentMm, ComponentMm, Annotated[float, Field(ge=0, le=1000)]]
    """Width along the wall, height, protrusion from the wall. Wall components are at most 5 m wide or tall
    (a box template of 5 m is 100 MB at the finest pixel size)."""
    mm_per_px: float = Field(default=5.0, ge=0.01, le=1000)
    colour: str | None = None
    """RGB image of the front (PNG/JPEG), relative to the library folder."""
    depth: str | None = None
    """float32 .npy of the protrusion in mm, or a 16-bit PNG in 0.1 mm."""
    free_standing: bool = Field(default=False, exclude_if=lambda value: not value)
    """An object standing on the floor (`pipeline.freestanding`), not hung on a wall: `size_mm` is then its
    width (front), height and depth, and it is recognised from its box and colour, never on a wall image."""
    views: tuple[str, ...] = Field(default=(), max_length=16, exclude_if=lambda views: not views)
    """More RGB images of a free-standing object (its sides, its top), relative to the library folder: a
    cluster is seen from whichever side faced the scanners."""


class LibraryFile(BaseModel):
    model_config = _RECORD

    objects: list[LibraryEntry]


class DetectParams(BaseModel):
    """Recognition and consensus (DESIGN.md §3.5–3.7), with the paper's defaults."""

    model_config = _PARAMETERS

    canny_start: float = Field(default=1.0, gt=0, le=10)
    canny_stop: float = Field(default=0.05, gt=0, le=10)
    """The Canny threshold decreases from start to stop on a scale normalised to the strongest gradient."""
    canny_steps: int = Field(default=10, ge=1, le=100)
    min_rho_depth: float = Field(default=0.55, ge=-1, le=1)
    min_rho_colour: float = Field(default=0.55, ge=-1, le=1)
    gradient_sigma_px: float = Field(default=1.6, ge=0, le=50)
    """Smoothing of depth before its gradient is correlated."""
    depth_scale_mm: float = Field(default=60.0, gt=0, le=10_000)
    """Protrusion mapped to full scale before edge detection; larger ones saturate."""
    protrusion_tolerance_mm: float = Field(default=4.0, ge=0, le=1000)
    protrusion_tolerance: float = Field(default=0.35, ge=0, le=10)
    """A candidate's protrusion may differ from the template's by the larger of these (mm, fraction)."""
    footprint_tolerance: float = Field(default=0.3, ge=0, le=10)
    wall_colour_distance: float = Field(default=28.0, ge=0, le=500)
    """Colour distance (0–255 RGB) below which a pixel looks like the wall."""
    min_region_mm: float = Field(default=40.0, gt=0, le=10_000)
    max_region_m: float = Field(default=1.0, gt=0, le=100)
    ratio_test: float = Field(default=0.8, gt=0, le=1)
    overlap_suppression: float = Field(default=0.3, ge=0, le=1)
    """Detections of different types overlapping more than this (IoU) are one object: the best scored wins."""


class FinishParams(BaseModel):
    """Wall finish classification (`pipeline.finishes`): texture of 4 × 4-pixel windows, then regions."""

    model_config = _PARAMETERS

    cell_px: int = Field(default=4, ge=1, le=64)
    """Orthoimage pixels per side of the window classified (the semantic-mapping seed's 4 × 4)."""
    trees: int = Field(default=30, ge=1, le=1000)
    """Extra-trees in the forest."""
    predict_stride: int = Field(default=2, ge=1, le=16)
    """Every this-many-th cell along rows and columns is classified; fusion fills the others (the fusion
    window averages 7 × 7 cells anyway, so classifying all of them costs 4× the time for the same map)."""
    smoothing_cells: int = Field(default=15, ge=1, le=101)
    """Class probabilities are averaged over this many cells square before each cell takes its best class."""
    min_region_m2: float = Field(default=0.04, ge=0, le=100)
    """Regions smaller than this join the finish around them (a poster's edge is no finish of its own)."""
    min_seen_px: int = Field(default=3, ge=1, le=4096)
    """A cell with fewer surface pixels seen takes the finish of its neighbours instead of its own."""


class UnknownParams(BaseModel):
    """Unknown mounted objects (`pipeline.unknowns`): what stands proud of a wall, unclaimed by the library."""

    model_config = _PARAMETERS

    min_protrusion_mm: float = Field(default=5.0, gt=0, le=1000)
    """Relief below this (or below three times the wall's depth noise) is wall: a poster is not an object."""
    min_size_mm: float = Field(default=50.0, gt=0, le=10_000)
    """An object's larger side along the wall is at least this ("larger than a few centimetres")."""
    min_side_mm: float = Field(default=30.0, gt=0, le=10_000)
    """...and its smaller side at least this: thinner relief is a cable, a seam or a door frame's edge."""
    max_size_m: float = Field(default=3.0, gt=0, le=100)
    """Relief larger than this is structure (a pillar, a misfit plane), not a mounted object."""
    edge_gap_m: float = Field(default=0.03, ge=0, le=10)
    """Relief reaching this close to the wall's foot stands on the floor (free-standing, not wall-mounted); this
    close to its head or its ends it is the ceiling or the neighbouring wall, seen edge on."""
    hidden_gap_m: float = Field(default=0.1, ge=0, le=1)
    """Relief either side of an upright strip the scans did not see (the shadow a chair or desk leg in front
    casts) narrower than this is one object: its edges are still the relief's outermost."""
    claimed_share: float = Field(default=0.2, ge=0, le=1)
    """Relief covering this share of a library detection's box is that detection's object, not an unknown."""
    max_depth_ratio: float = Field(default=2.0, gt=0, le=100)
    """A box deeper than this many times its smaller side is a panel seen edge on (a door leaf standing open, a
    shelf's side), not a mounted object."""
    library_size_mm: float = Field(default=10.0, ge=0, le=1000)
    """A box no larger than a library object's width and height by more than this (or `library_size` of the
    size), at least 40 % of them (part may be hidden), and within the depth tolerance of its protrusion, is that
    object missed by the recognisers (the crane seed's retrieval by size), not an unknown one."""
    library_size: float = Field(default=0.1, ge=0, le=10)
    library_depth_mm: float = Field(default=4.0, ge=0, le=1000)
    library_depth: float = Field(default=0.35, ge=0, le=10)
    """The depth tolerance of the retrieval by size: the larger of these (mm, share), as `DetectParams`'."""


Channel = Annotated[int, Field(ge=0, le=255)]
class FreeStandingParams(BaseModel):
    """Free-standing objects (`pipeline.freestanding`): floor and walls removed, the rest clustered, each cluster
    boxed and recognised by size and colour."""

    model_config = _PARAMETERS

    voxel_m: float = Field(default=0.01, gt=0, le=0.2)
    """Points are thinned to one per voxel of this size first (the clustering's cost is per point)."""
    floor_band_m: float = Field(default=0.02, ge=0, le=0.5)
    """Points this close above the floor are floor."""
    wall_band_m: float = Field(default=0.04, ge=0, le=0.5)
    """Points this close in front of a wall face (or up to `behind_wall_m` behind it) are wall."""
    behind_wall_m: float = Field(default=0.12, ge=0, le=1)
    """...behind a face: recessed door leaves and reveals are wall, not objects."""
    top_m: float = Field(default=2.2, gt=0, le=10)
    """Objects are looked for up to this height over the storey's floor (lamps and ceilings are not)."""
    cluster_eps_m: float = Field(default=0.05, gt=0, le=1)
    cluster_min_points: int = Field(default=12, ge=1, le=10_000)
    """DBSCAN's neighbourhood radius and core size (Open3D `cluster_dbscan`)."""
    min_points: int = Field(default=150, ge=1)
    """Clusters of fewer voxels are noise or a glimpse of something."""
    min_size_m: float = Field(default=0.2, gt=0, le=10)
    """An object's largest extent is at least this (the issue's "larger than 20 cm")."""
    max_size_m: float = Field(default=2.5, gt=0, le=100)
    """...and its footprint's longest side at most this (a flight of stairs is no object)."""
    min_thickness_m: float = Field(default=0.08, ge=0, le=10)
    """A footprint thinner than this is a door leaf when it is within `door_reach_m` of a door opening..."""
    door_reach_m: float = Field(default=0.2, ge=0, le=5)
    """...in plan (a leaf is hinged at its opening's edge); elsewhere it is an object seen from its front only."""
    standing_m: float = Field(default=0.08, ge=0, le=1)
    """A cluster's lowest point is at most this above the floor: it stands, it does not hang."""
    near_wall_m: float = Field(default=0.6, ge=0, le=10)
    """Its footprint is at most this far from a wall face (objects stand against walls)."""
    size_tolerance: float = Field(default=0.3, ge=0, le=10)
    """A library entry fits a cluster whose width and height are within this share of the entry's."""
    colour_scale: float = Field(default=80.0, gt=0, le=500)
    """RGB distance at which the colour cue has fallen to 1/e (light and exposure tint what was scanned)."""
    min_score: float = Field(default=0.3, ge=0, le=1)
    """Clusters recognised as no entry this well are left out (they are reported as unrecognised)."""


class Alternative(BaseModel):
    """A type a detection could be instead (DESIGN.md §4.4)."""

    model_config = _RECORD

    type: str
    score: float = Field(ge=0, le=1)


UNKNOWN = "unknown"
"""The `type` of a detection or truth object that matches no library type but stands proud of its wall
(DESIGN.md §4.4; `pipeline.unknowns`)."""
class OrientedBox(BaseModel):
    """A free-standing object's box (DESIGN.md §4.4): upright, turned about Z only."""

    model_config = _RECORD

    center: Point
    """The box's centre, world metres."""
    size: tuple[Length, Length, Length]
    """Along the box's own x (turned by `yaw_deg` from world X), its y, and Z; metres."""
    yaw_deg: float = Field(ge=-180, le=180, allow_inf_nan=False)
    """Turn of the box's x axis from world X about +Z, degrees (counter-clockwise seen from above)."""


class Detection(BaseModel):
    """One recognised component (DESIGN.md §4.4), on a wall or (`wall` None, with a `box`) free-standing."""

    model_config = _RECORD

    id: str
    type: str
    wall: str | None
    """The wall face it hangs on; None for a free-standing object, which has a `box` instead."""
    center: Point
    """On the wall plane at the object's in-plane centre, world metres (free-standing: the box's centre)."""
    u: Metres
    v: Metres
    """The centre in the wall frame, metres (free-standing: 0, there is no wall frame)."""
    width: Length
    height: Length
    score: float
    rho_depth: float | None = None
    rho_colour: float | None = None
    alpha: float
    source: Literal["depth", "colour", "both"]
    status: Literal["proposed", "confirmed", "rejected"] = "proposed"
    storey: str | None = None
    room: str | None = None
    """Of the wall face the detection is on (DESIGN.md §4.4, wave 2)."""
    alternatives: list[Alternative] = Field(default_factory=list)
    """Runner-up types, best first, each with the probability that it is the right one (wave 2)."""
    depth: Length | None = None
    """Measured protrusion from the wall, metres (`pipeline.unknowns` measures it for `unknown` objects)."""
    colour: tuple[Channel, Channel, Channel] | None = None
    """Mean RGB (0–255) of the object's front as scanned, for an `unknown` object (`pipeline.unknowns`)."""
    roll_deg: float = Field(default=0.0, gt=-90, le=90, exclude_if=lambda value: value == 0.0)
    """An `unknown` object's turn in its wall's plane: of its width axis from `u` toward `v` (counter-clockwise
    as seen from the room), degrees; `width` and `height` are along its own axes. 0 (level, and not written)
    for everything else."""
    box: OrientedBox | None = Field(default=None, exclude_if=lambda box: box is None)
    """A free-standing object's oriented box (issue 15, part 3); None for a wall component, whose record is
    then written as before (no `box` key)."""

    @model_validator(mode="after")
    def _placed(self) -> Detection:
        """On a wall or in a box: a detection with neither has no place to draw, check or export."""
        if self.wall is None and self.box is None:
            raise PydanticCustomError("no_place", "a detection with no wall (free-standing) needs its box")
        return self

    @property
    def free_standing(self) -> bool:
        return self.wall is None


@with_config(ConfigDict(extra="allow", allow_inf_nan=False))
class ContractWall(TypedDict):
    """A wall as a detections file lists it (DESIGN.md §4.4): checked, but kept the dict it travels as."""

    id: Annotated[str, Field(min_length=1)]
    origin: Vector
    u: Vector
    v: NotRequired[Vector]
    normal: Vector
    width: WallLength
    height: WallLength


_CONTRACT_WALL = TypeAdapter(ContractWall)


def check_wall_frame(wall: dict[str, Any]) -> dict[str, Any]:
    """A wall's u, normal (and v when given) unit and mutually perpendicular: a zero or skewed axis would give
    NaN geometry in the USD export and failures in the IFC and BCF writers."""
    axes: dict[str, Sequence[float]] = {name: wall[name] for name in ("u", "normal", "v") if name in wall}
    if (problem := frame_problem(axes)) is not None:
        raise PydanticCustomError("wall_frame", problem)  # `describe` names the wall by its id
    return wall


WallDict = Annotated[dict[str, Any], BeforeValidator(_CONTRACT_WALL.validate_python),
                     AfterValidator(check_wall_frame)]
"""A wall record as it travels (a dict, see `WallFrame.from_wall` for its frame), checked as a `ContractWall`."""


class DetectionsFile(BaseModel):
    """`asis detect --out` (DESIGN.md §4.4), with the parameters used and the walls left out."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    walls: list[WallDict]
    detections: list[Detection]
    finishes: list[WallFinishes] = Field(default_factory=list)
    """Per wall its finish regions (`pipeline.finishes`), when `asis detect` classified them."""
    floors: list[FloorFinishes] = Field(default_factory=list)
    """Per storey its floor finish regions (`pipeline.finishes.floors`), when `asis detect` classified them."""

    @field_validator("walls")
    @classmethod
    def _distinct_walls(cls, walls: list[dict]) -> list[dict]:
        """Detections name their wall by id: two walls of one id make that ambiguous."""
        _refuse_repeated("wall", [str(wall["id"]) for wall in walls])
        return walls

    @field_validator("detections")
    @classmethod
    def _distinct_and_hosted(cls, detections: list[Detection], info: ValidationInfo) -> list[Detection]:
        """A detection id is its element's GlobalId seed (two would export one id twice, invalid IFC), and its
        `wall` must be a wall of the file to give it a face frame."""
        _refuse_repeated("detection", [d.id for d in detections])
        walls = info.data.get("walls")
        if walls is not None:  # None: the walls were refused already
            known = {wall["id"] for wall in walls}
            for detection in detections:
                if detection.wall is not None and detection.wall not in known:
                    raise PydanticCustomError("unknown_wall", f"detection {detection.id!r} is on wall "
                                              f"{detection.wall!r}, which the file does not list")
        return detections


class TruthStorey(BaseModel):
    """A storey of a building truth: the heights its rooms' floors and ceilings are at, world metres."""

    model_config = _RECORD

    id: str = Field(min_length=1)
    name: str
    floor_z: Metres
    ceiling_z: Metres


class TruthFinish(BaseModel):
    model_config = _RECORD

    paint: tuple[int, int, int]
    """Wall paint, RGB 0–255."""
    tiled: bool = False
    """Some of the room's faces carry glossy tiles (see `TruthFace.tiles`)."""


class TruthFinishRegion(BaseModel):
    """A rectangle of a face in one finish (`pipeline.finishes.classes.FINISHES`), face metres."""

    model_config = _RECORD

    finish: Finish
    u0: Metres
    v0: Metres
    u1: Metres
    v1: Metres


class TruthFloorRegion(BaseModel):
    """A rectangle of a room's floor in one finish (`pipeline.finishes.classes.FLOOR_FINISHES`), world metres."""

    model_config = _RECORD

    finish: FloorFinish
    x0: Metres
    y0: Metres
    x1: Metres
    y1: Metres


class TruthRoom(BaseModel):
    model_config = _RECORD

    id: str = Field(min_length=1)
    storey: str
    name: str
    kind: str
    """office, meeting, storage, kitchen, bathroom, corridor or stair."""
    polygon: list[tuple[Metres, Metres]] = Field(min_length=3)
    """Plan outline (x, y) between the room's wall faces, counter-clockwise, world metres."""
    finish: TruthFinish
    floor: list[TruthFloorRegion] = Field(default_factory=list)
    """The room's floor finishes in painting order: a later region covers an earlier one (the first spans the
    room); empty in a truth written before floors had finishes."""


class TruthOpening(OpeningRecord):
    """A door or window in a face's frame; `open` for a door whose leaf stands open (a hole through the wall)."""

    open: bool = False


class TruthFace(BaseModel):
    """The part of a wall one room sees, in the frame of DESIGN.md §3, from the room's corner to corner."""

    model_config = _RECORD

    id: str = Field(min_length=1)
    wall: str
    storey: str
    room: str
    origin: Point
    u: UnitPoint
    v: UnitPoint = (0.0, 0.0, 1.0)
    normal: UnitPoint
    width: WallLength
    height: WallLength
    thickness: Length
    """Of the wall, metres."""
    openings: list[TruthOpening] = Field(default_factory=list)
    tiles: list[tuple[Metres, Metres, Metres, Metres]] = Field(default_factory=list)
    """(u0, v0, u1, v1) bands of glossy tiles, face metres."""
    finishes: list[TruthFinishRegion] = Field(default_factory=list)
    """The face's finishes in painting order: a later region covers an earlier one (the first spans the face)."""
    covered: list[tuple[Metres, Metres, Metres, Metres]] = Field(default_factory=list)
    """(u0, v0, u1, v1) of what hangs on the face (components, posters, radiators), face metres: there the
    finish is not seen, so finish accuracy is not measured."""

    @model_validator(mode="after")
    def _orthonormal(self) -> TruthFace:
        if (problem := frame_problem({"u": self.u, "normal": self.normal, "v": self.v})) is not None:
            raise PydanticCustomError("wall_frame", problem)
        return self


class TruthWallBody(BaseModel):
    """A physical wall: its faces (one per room it bounds, on one or both sides) and its thickness."""

    model_config = _RECORD

    id: str = Field(min_length=1)
    storey: str
    faces: list[str] = Field(min_length=1)
    thickness: Length
    outer: bool = False


class TruthStair(BaseModel):
    """A straight flight in a stairwell open between two storeys. Over the void the stairwell's walls run on
    between the lower ceiling and the upper floor; that band belongs to no face."""

    model_config = _RECORD

    rooms: tuple[str, str]
    """The stairwell on the lower and on the upper storey."""
    void: list[tuple[Metres, Metres]] = Field(min_length=3)
    """Plan outline of the hole through the upper floor, world metres."""
    risers: int = Field(ge=1)
    riser: Length
    going: Length


class BuildingTruth(BaseModel):
    """`walls_truth.json` of a generated building: storeys, rooms, the faces each room sees and the walls they
    belong to, so a building segmentation (storeys, rooms, faces, partitions' two faces) can be measured."""

    model_config = _RECORD

    storeys: list[TruthStorey] = Field(min_length=1)
    rooms: list[TruthRoom]
    faces: list[TruthFace]
    walls: list[TruthWallBody]
    stairs: list[TruthStair] = Field(default_factory=list)

    @model_validator(mode="after")
    def _consistent(self) -> BuildingTruth:
        """Ids distinct, and every reference (a face's room, storey and wall, a wall's faces) to a listed one."""
        for what, ids in (("storey", [s.id for s in self.storeys]), ("room", [r.id for r in self.rooms]),
                          ("face", [f.id for f in self.faces]), ("wall", [w.id for w in self.walls])):
            _refuse_repeated(what, ids)
        storeys, rooms = {s.id for s in self.storeys}, {r.id for r in self.rooms}
        faces, walls = {f.id for f in self.faces}, {w.id for w in self.walls}
        references = [(f"room {r.id!r}", "storey", r.storey, storeys) for r in self.rooms]
        references += [(f"face {f.id!r}", kind, ref, known) for f in self.faces
                       for kind, ref, known in (("storey", f.storey, storeys), ("room", f.room, rooms),
                                                ("wall", f.wall, walls))]
        references += [(f"wall {w.id!r}", "face", face, faces) for w in self.walls for face in w.faces]
        references += [(f"wall {w.id!r}", "storey", w.storey, storeys) for w in self.walls]
        for owner, kind, ref, known in references:
            if ref not in known:
                raise PydanticCustomError("unknown_reference", f"{owner} names {kind} {ref!r}, which is not listed")
        return self


def _refuse_repeated(what: str, ids: list[str]) -> None:
    seen: set[str] = set()
    for key in ids:
        if key in seen:
            raise PydanticCustomError("repeated_id", f"{what} id {key!r} is given twice")
        seen.add(key)


M = TypeVar("M", bound=BaseModel)


Refusal = Callable[[str, str], AsisError]
"""Builds the error for (file, problem); by default `error(f"{file}: {problem}")`."""


def read_json_model(path: Path | str, model: type[M], what: str, *, error: type[AsisError] = AsisError,
                    max_bytes: int = MAX_DOCUMENT_BYTES, refuse: Refusal | None = None) -> M:
    """The JSON document at `path` validated as `model`: the one reader of every JSON file asis takes in.

    Args:
        path: the file (project.json, library.json, a truth or detections file, a cache summary).
        model: the pydantic record it must hold; its field ranges are the checks.
        what: what the file is, for messages ("truth file").
        error: the `AsisError` subclass raised (ProjectError for a project file, LibraryError for a library).
        max_bytes: larger files are refused before being read.
        refuse: builds the error from (file, problem) instead, for errors of another form (`ScanError`).

    Returns the validated record. Raises `error` with one line `FILE: field.path: problem` for a missing,
    unreadable, oversized, non-UTF-8, malformed, too deeply nested or invalid document.
    """
    path = Path(path)
    fail = refuse or _refusal(error)
    if path.is_dir():
        raise fail(str(path), f"a folder, not a {what}")
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise fail(str(path), f"{size / 2**20:.0f} MB is more than the {max_bytes // 2**20} MB a {what} may have")
        data = path.read_bytes()
    except FileNotFoundError:
        raise fail(str(path), f"no such {what}") from None
    except OSError as problem:
        raise fail(str(path), f"cannot read this {what} ({os_cause(problem)})") from None
    return parse_json_model(str(path), data, model, what, refuse=fail)


def parse_json_model(name: str, data: bytes, model: type[M], what: str, *,
                     error: type[AsisError] = AsisError, refuse: Refusal | None = None) -> M:
    """`data` (a file's bytes, e.g. an upload named `name`) validated as `model`; see `read_json_model`."""
    fail = refuse or _refusal(error)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as problem:
        raise fail(name, f"not a {what}: not UTF-8 text (byte 0x{data[problem.start]:02x} at offset "
                         f"{problem.start})") from None
    try:
        # pydantic's own parser: a depth limit instead of RecursionError, and 1e999 comes back as inf, which
        # the models refuse
        raw = pydantic_core.from_json(text)
    except ValueError as problem:
        raise fail(name, f"not valid JSON ({problem})") from None
    try:
        return model.model_validate(raw)
    except ValidationError as problem:
        raise fail(name, describe(problem, raw)) from None


def _refusal(error: type[AsisError]) -> Refusal:
    return lambda name, problem: error(f"{name}: {problem}")
