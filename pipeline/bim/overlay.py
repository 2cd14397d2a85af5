"""The design drawn over the scans of an aligned project: its wall faces as outlines, its components as marks,
and how far each scanned wall lies from the design (measured as `asis align` measures it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.bim.align import measure_alignment
from pipeline.bim.federation import read_federation
from pipeline.bim.surfaces import DesignSurfaces, read_design_surfaces
from pipeline.errors import AsisError
from pipeline.library import Library
from pipeline.project import Project

FACE_COLOUR = (40, 110, 230)
COMPONENT_COLOUR = (230, 120, 20)
LIFT_M = 0.03
"""Outlines stand this far in front of the design's faces, so the scanned wall images (on the same planes once
aligned) do not hide them from inside a room."""


@dataclass(frozen=True)
class DesignOverlay:
    """Line segments in world metres, ready for a line-segment scene node."""

    segments: np.ndarray
    """(N, 2, 3) float64: each designed wall face's outline, then a cross on each designed component (of a
    library type or not)."""
    colours: np.ndarray
    """(N, 2, 3) uint8."""
    designs: list[str]
    surfaces: DesignSurfaces
    """The design's surfaces, to measure walls found later against."""
    components: int = 0
    """How many designed components are marked."""
    residuals_mm: dict[str, float | None] = field(default_factory=dict)
    """Scanned wall id → its plane residual against the design, mm (None: matched no designed wall), measured
    as `asis align` measures it."""
    rms_mm: float | None = None


def design_paths(project: Project) -> list[Path]:
    """The design files the project was aligned to, as `asis align` stored them."""
    alignment = project.record.alignment
    if alignment is None:
        return []
    return [Path(p) if Path(p).is_absolute() else project.folder / p for p in alignment.designs]


def design_overlay(project: Project, library: Library, walls: list[dict]) -> DesignOverlay | None:
    """The design of an aligned project over its scans, None when it is not aligned.

    Args:
        project: the project; its alignment names the design files.
        library: types the design's components (for their place on their wall's face).
        walls: the project's walls now (detections-file dicts, in the design's frame): their residuals
            against the design are measured here, so they are those of the walls the app shows.

    Raises `AsisError` when a design file it was aligned to can no longer be read.
    """
    paths = design_paths(project)
    if not paths:
        return None
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise AsisError(f"{missing[0]}: the design this project was aligned to is no longer there")
    surfaces = read_design_surfaces(paths)
    faces = surfaces.faces
    u = faces.u
    corners = []
    for k in range(len(faces)):
        base = faces.normal[k] * faces.offset[k]  # on the plane, at height 0 (the normal is horizontal)
        (s0, s1), (z0, z1) = faces.s_range[k], faces.z_range[k]
        lifted = base + faces.normal[k] * LIFT_M
        corners.append([lifted + u[k] * s + np.array([0.0, 0.0, z]) for s, z in ((s0, z0), (s1, z0), (s1, z1),
                                                                                 (s0, z1))])
    outline = np.array(corners, float).reshape(-1, 4, 3)
    face_segments = np.stack([outline, np.roll(outline, -1, axis=1)], axis=2).reshape(-1, 2, 3)
    federation = read_federation(paths, library)
    components = federation.components + federation.not_checked
    crosses = []
    for element in components:
        half = 0.5 * (np.asarray(element.size, float)[0] if element.size is not None else 0.1)
        along = np.array([-element.face_normal[1], element.face_normal[0], 0.0]) if element.face_normal is not None \
            else np.array([1.0, 0.0, 0.0])
        up = np.array([0.0, 0.0, half])
        centre = element.center + (np.zeros(3) if element.face_normal is None else element.face_normal * LIFT_M)
        crosses.append([centre - along * half - up, centre + along * half + up])
        crosses.append([centre - along * half + up, centre + along * half - up])
    cross_segments = np.array(crosses, float).reshape(-1, 2, 3)
    colours = np.concatenate([np.tile(np.array(FACE_COLOUR, np.uint8), (len(face_segments), 2, 1)),
                              np.tile(np.array(COMPONENT_COLOUR, np.uint8), (len(cross_segments), 2, 1))])
    residuals, rms = wall_residuals(walls, surfaces)
    return DesignOverlay(np.concatenate([face_segments, cross_segments]), colours, [p.name for p in paths],
                         surfaces, len(components), residuals, rms)


def wall_residuals(walls: list[dict], surfaces: DesignSurfaces) -> tuple[dict[str, float | None], float | None]:
    """Each wall's plane residual against the design, mm (None: on no designed wall), and their RMS."""
    if not walls:
        return {}, None
    measured = measure_alignment(np.eye(4), walls, surfaces)
    return {fit.id: fit.residual_mm for fit in measured.walls}, measured.rms_mm
