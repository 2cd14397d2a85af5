"""Pydantic records shared by the pipeline, the CLI and the app; each field documents its units."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

PROJECT_SCHEMA_VERSION = 1


class ScanRecord(BaseModel):
    """One scan of a project, as read at `asis init`."""

    model_config = ConfigDict(extra="forbid")

    name: str
    """Unique within the project: file name, `#k` for the k-th scan of a multi-scan E57."""
    path: str
    """Source file, relative to the project folder when inside it, else absolute."""
    index_in_file: int = 0
    points: int
    """Points kept (after dropping non-finite ones)."""
    has_colour: bool
    origin: tuple[float, float, float] | None = None
    """Scanner position, world metres."""
    dropped_nonfinite: int = 0
    warnings: list[str] = Field(default_factory=list)
    source_size: int
    """Bytes of the source file when read: the cache is rebuilt when it changes."""
    source_mtime_ns: int


class WallParams(BaseModel):
    """Structural segmentation (DESIGN.md §3.1): RANSAC on a subsample, least-squares refit on all inliers."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sample_points: int = 200_000
    """Subsample size for normals and RANSAC."""
    ransac_distance_m: float = 0.02
    ransac_iterations: int = 1000
    max_tilt_deg: float = 5.0
    """Planes further than this from vertical are not walls."""
    min_width_m: float = 1.0
    """Shorter vertical planes (doors, cabinets, radiators) are not walls."""
    min_inlier_fraction: float = 0.002
    """Planes with fewer of the sampled points than this are clutter."""
    merge_angle_deg: float = 2.0
    merge_offset_m: float = 0.03
    """Coplanar pieces closer than this along the normal are one wall."""
    max_gap_m: float = 2.5
    """A wall plane with a longer gap without points is two walls."""
    ceiling_reach_m: float = 0.4
    """A wall reaches to within this of the ceiling; furniture and doors do not."""
    min_coverage: float = 0.5
    """Share of the 10 cm cells over a wall's span that must hold points (doors, shadows leave gaps)."""
    seed: int = 0


class OrthoParams(BaseModel):
    """Rasterisation of each wall into the RGB-D orthoimage J_CD (DESIGN.md §3.2–3.4)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    pixel_size_m: float = 0.005
    band_behind_m: float = 0.15
    """Points this far behind the plane are kept: recessed doors, window reveals."""
    band_front_m: float = 0.30
    """Points this far in front are kept: protruding objects."""
    front_layer_m: float = 0.012
    """Points within this of a pixel's front-most point form its front layer."""
    pinhole_px: int = 2
    """Holes up to this radius inside observed surface are filled."""
    spike_mm: float = 15.0
    """Single-pixel depth spikes beyond this from their 3×3 median are outliers and replaced."""
    opening_min_m: float = 0.4
    """Smallest side of a door or window."""
    illumination_scale_m: float = 0.3
    """Light varies more slowly than this across a wall; colour variation faster than it is kept."""


class OpeningRecord(BaseModel):
    """A door or window, as a rectangle in its wall's frame (metres)."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["door", "window"]
    u0: float
    v0: float
    u1: float
    v1: float


class WallRecord(BaseModel):
    """One wall: its frame (DESIGN.md §3, §4.4) in world metres, and how well the scans support it."""

    model_config = ConfigDict(extra="forbid")

    id: str
    origin: tuple[float, float, float]
    """Bottom-left corner seen from the room."""
    u: tuple[float, float, float]
    """Horizontal, to the right seen from the room."""
    v: tuple[float, float, float] = (0.0, 0.0, 1.0)
    normal: tuple[float, float, float]
    """Into the room: u × v = normal."""
    width: float
    height: float
    inliers: int = 0
    """Points of all scans on the plane."""
    rms_mm: float = 0.0
    """Residual of the plane fit."""
    openings: list[OpeningRecord] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)

    def contract(self) -> dict:
        """The wall as listed in a detections file (DESIGN.md §4.4)."""
        return self.model_dump(include={"id", "origin", "u", "v", "normal", "width", "height"})


class ProjectFile(BaseModel):
    """`project.json`: what a project is made of. Everything derived lives in `cache/`."""

    model_config = ConfigDict(extra="forbid")

    schema_version: Literal[1] = PROJECT_SCHEMA_VERSION
    name: str
    offset: tuple[float, float, float]
    """World offset, metres: world = local + offset. Local coordinates are float32."""
    scans: list[ScanRecord]
    library: str | None = None
    """Object library folder (DESIGN.md §4.3), relative to the project folder when inside it."""
    walls: WallParams = Field(default_factory=WallParams)
    """Segmentation parameters; edit to tune, outputs record the ones they were made with."""
    ortho: OrthoParams = Field(default_factory=OrthoParams)


class LibraryEntry(BaseModel):
    """One object of a library folder's `library.json` (DESIGN.md §4.3)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    ifc_class: str = "IfcBuildingElementProxy"
    predefined_type: str = "USERDEFINED"
    size_mm: tuple[float, float, float]
    """Width along the wall, height, protrusion from the wall."""
    mm_per_px: float = Field(default=5.0, gt=0)
    colour: str | None = None
    """RGB image of the front (PNG/JPEG), relative to the library folder."""
    depth: str | None = None
    """float32 .npy of the protrusion in mm, or a 16-bit PNG in 0.1 mm."""


class LibraryFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    objects: list[LibraryEntry]


class DetectParams(BaseModel):
    """Recognition and consensus (DESIGN.md §3.5–3.7), with the paper's defaults."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    canny_start: float = 1.0
    canny_stop: float = 0.05
    """The Canny threshold decreases from start to stop on a scale normalised to the strongest gradient."""
    canny_steps: int = 10
    min_rho_depth: float = 0.55
    min_rho_colour: float = 0.55
    gradient_sigma_px: float = 1.6
    """Smoothing of depth before its gradient is correlated."""
    depth_scale_mm: float = 60.0
    """Protrusion mapped to full scale before edge detection; larger ones saturate."""
    protrusion_tolerance_mm: float = 4.0
    protrusion_tolerance: float = 0.35
    """A candidate's protrusion may differ from the template's by the larger of these (mm, fraction)."""
    footprint_tolerance: float = 0.3
    wall_colour_distance: float = 28.0
    """Colour distance (0–255 RGB) below which a pixel looks like the wall."""
    min_region_mm: float = 40.0
    max_region_m: float = 1.0
    ratio_test: float = 0.8
    overlap_suppression: float = 0.3
    """Detections of different types overlapping more than this (IoU) are one object: the best scored wins."""


class Detection(BaseModel):
    """One recognised component (DESIGN.md §4.4)."""

    model_config = ConfigDict(extra="forbid")

    id: str
    type: str
    wall: str
    center: tuple[float, float, float]
    """On the wall plane at the object's in-plane centre, world metres."""
    u: float
    v: float
    """The centre in the wall frame, metres."""
    width: float
    height: float
    score: float
    rho_depth: float | None = None
    rho_colour: float | None = None
    alpha: float
    source: Literal["depth", "colour", "both"]
    status: Literal["proposed", "confirmed", "rejected"] = "proposed"


class DetectionsFile(BaseModel):
    """`asis detect --out` (DESIGN.md §4.4), with the parameters used and the walls left out."""

    model_config = ConfigDict(extra="allow")

    walls: list[dict]
    detections: list[Detection]
