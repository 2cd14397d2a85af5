"""Scene façade over viser: what asis puts in the 3-D view, named the way viser names things.

The browser gets a decimated preview of the scans (a point budget; viser has no level of detail and sends
every point) in coordinates recentred on the project, since viser's float16 positions lose precision far
from the origin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import viser

from pipeline.io import Scan

ScanColouring = Literal["RGB", "per scan", "height"]

_SCAN_TINTS = np.array([[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180],
                        [70, 240, 240], [240, 50, 230], [210, 245, 60]], np.uint8)


@dataclass
class ScanHandle:
    scan: Scan
    cloud: viser.PointCloudHandle
    station: viser.FrameHandle | None
    sample: np.ndarray
    """Indices into the scan's points of the preview."""


def preview_indices(n_points: np.ndarray, budget: int, seed: int = 0) -> list[np.ndarray]:
    """A uniform random sample of each scan, sharing `budget` in proportion to their sizes."""
    total = int(n_points.sum())
    rng = np.random.default_rng(seed)
    samples = []
    for n in n_points:
        take = int(n) if total <= budget else int(round(budget * int(n) / total))
        samples.append(np.sort(rng.choice(int(n), size=take, replace=False)) if take < n else np.arange(n))
    return samples


def scene_centre(scans: list[Scan]) -> np.ndarray:
    """Centre of the bounding box of all scans, local frame: the viewer's origin."""
    low = np.min([s.xyz.min(axis=0) for s in scans], axis=0)
    high = np.max([s.xyz.max(axis=0) for s in scans], axis=0)
    return ((low.astype(np.float64) + high) / 2.0)


def add_scans(
    server: viser.ViserServer, scans: list[Scan], *, point_budget: int, centre: np.ndarray, point_size: float = 0.01,
    first_index: int = 0,
) -> list[ScanHandle]:
    """Previews of `scans` sharing `point_budget`, named by their index in the project from `first_index`."""
    samples = preview_indices(np.array([s.n_points for s in scans]), point_budget)
    handles = []
    for k, (scan, sample) in enumerate(zip(scans, samples), start=first_index):
        points = (np.asarray(scan.xyz[sample], np.float64) - centre).astype(np.float32)
        cloud = server.scene.add_point_cloud(
            f"/scans/{k:03d}", points, np.asarray(scan.rgb[sample]), point_size=point_size,
            precision="float32", point_shape="square",
        )
        station = None
        if scan.origin is not None:
            station = server.scene.add_frame(
                f"/stations/{k:03d}", position=tuple(scan.origin - centre), axes_length=0.3, axes_radius=0.01
            )
        handles.append(ScanHandle(scan, cloud, station, sample))
    return handles


def scan_colours(handle: ScanHandle, index: int, colouring: ScanColouring) -> np.ndarray:
    """Colours of a scan preview under `colouring`."""
    if colouring == "RGB":
        return np.asarray(handle.scan.rgb[handle.sample])
    if colouring == "per scan":
        return np.broadcast_to(_SCAN_TINTS[index % len(_SCAN_TINTS)], (len(handle.sample), 3)).copy()
    z = np.asarray(handle.scan.xyz[handle.sample, 2], np.float32)
    low, high = np.percentile(z, [1, 99]) if len(z) else (0.0, 1.0)
    t = np.clip((z - low) / max(high - low, 1e-6), 0, 1)
    return (np.column_stack([t, 1 - np.abs(2 * t - 1), 1 - t]) * 255).astype(np.uint8)


STATUS_COLOURS = {"proposed": (250, 200, 30), "confirmed": (40, 180, 60), "rejected": (220, 50, 50)}
EVALUATION_COLOURS = {"tp": (40, 180, 60), "fp": (220, 50, 50), "missed": (40, 90, 230)}
SOURCE_COLOURS = {"depth": (0, 200, 220), "colour": (220, 0, 200)}
"""The paper's Figure 5: found in depth only cyan, in colour only magenta."""
TRUTH_COLOUR = (255, 255, 255)
_OPENING_COLOURS = {"door": (255, 140, 0), "window": (0, 200, 255)}


def wall_rotation(wall: dict) -> np.ndarray:
    """wxyz quaternion turning viser's image plane (x right, y up, facing +z) onto the wall (u, v, normal)."""
    from scipy.spatial.transform import Rotation

    matrix = np.column_stack([wall["u"], wall["v"], wall["normal"]])
    x, y, z, w = Rotation.from_matrix(matrix).as_quat()
    return np.array([w, x, y, z])


def add_wall(server: viser.ViserServer, wall: dict, image: np.ndarray, centre_world: np.ndarray
             ) -> viser.ImageHandle:
    """The wall's orthoimage as a textured rectangle on its plane, just in front of the scan points."""
    origin, u, v, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "v", "normal"))
    middle = origin + u * wall["width"] / 2 + v * wall["height"] / 2 + normal * 0.004 - centre_world
    small = image[::2, ::2] if max(image.shape[:2]) > 2048 else image  # texture size stays within WebGL limits
    return server.scene.add_image(f"/walls/{wall['id']}", small, wall["width"], wall["height"], format="jpeg",
                                  wxyz=wall_rotation(wall), position=tuple(middle))


def add_openings(server: viser.ViserServer, wall: dict, centre_world: np.ndarray) -> None:
    """Each door and window of the wall outlined on its plane."""
    openings = wall.get("openings", [])
    if not openings:
        return
    origin, u, v, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "v", "normal"))
    segments, colours = [], []
    for opening in openings:
        corners = [origin + u * a + v * b + normal * 0.006 - centre_world for a, b in
                   ((opening["u0"], opening["v0"]), (opening["u1"], opening["v0"]), (opening["u1"], opening["v1"]),
                    (opening["u0"], opening["v1"]))]
        segments += [(corners[k], corners[(k + 1) % 4]) for k in range(4)]
        colours += [[_OPENING_COLOURS.get(opening["kind"], (255, 255, 255))] * 2] * 4
    server.scene.add_line_segments(f"/openings/{wall['id']}", np.asarray(segments, np.float32),
                                   np.asarray(colours, np.uint8), thickness=3.0, thickness_units="screen")


def add_detection(server: viser.ViserServer, detection, wall: dict, centre_world: np.ndarray, *,
                  selected: bool = False, colour: tuple[int, int, int] | None = None,
                  mark_source: bool = False) -> viser.BoxHandle:
    """A detection as a thin box on its wall with its type and score, coloured by review status unless
    `colour` is given (solid when selected, wireframe otherwise); with `mark_source`, one found in only one
    modality gets a second outline in that modality's colour."""
    normal = np.asarray(wall["normal"], float)
    position = np.asarray(detection.center, float) + normal * 0.015 - centre_world
    name = f"/detections/{detection.id}"
    box = server.scene.add_box(
        name, color=colour or STATUS_COLOURS[detection.status],
        dimensions=(detection.width, detection.height, 0.02 if not selected else 0.05),
        wireframe=not selected, wxyz=wall_rotation(wall), position=tuple(position))
    server.scene.add_label(f"{name}/label", f"{detection.type} {detection.score:.2f}",
                           position=(-detection.width / 2, detection.height / 2 + 0.035, 0.0),
                           font_screen_scale=0.6, depth_test=True)
    if mark_source and detection.source in SOURCE_COLOURS:
        server.scene.add_box(f"{name}/source", color=SOURCE_COLOURS[detection.source],
                             dimensions=(detection.width + 0.02, detection.height + 0.02, 0.02), wireframe=True)
    return box


def add_truth(server: viser.ViserServer, element, wall: dict, centre_world: np.ndarray) -> None:
    """A ground-truth object as a white outline just off the wall, behind the detections' boxes."""
    position = np.asarray(element.center, float) + np.asarray(wall["normal"], float) * 0.008 - centre_world
    server.scene.add_box(f"/truth/{element.id}", color=TRUTH_COLOUR, dimensions=(element.width, element.height,
                                                                                 0.004),
                         wireframe=True, wxyz=wall_rotation(wall), position=tuple(position))


def add_missed(server: viser.ViserServer, name: str, truth_object, wall: dict, centre_world: np.ndarray) -> None:
    """A truth object no detection matched, as a blue box on its wall."""
    size = truth_object.size or (0.1, 0.1, 0.02)
    position = np.asarray(truth_object.center, float) + np.asarray(wall["normal"], float) * 0.015 - centre_world
    server.scene.add_box(name, color=EVALUATION_COLOURS["missed"], dimensions=(size[0], size[1], 0.03),
                         wireframe=True, wxyz=wall_rotation(wall), position=tuple(position))
