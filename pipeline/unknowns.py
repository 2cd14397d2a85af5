"""Unknown mounted objects measured as boxes (issue 15 part 2; the crane seed's edges → lines → cuboid).

What stands proud of a wall, is larger than a few centimetres and is claimed by no library detection is
proposed as type `unknown` with its box: width and height from the relief's four edges, each a straight line
through the sub-pixel half-height crossings of the rows (or columns) through the object, so a 5 mm pixel still
gives an edge to a millimetre or two; depth from the relief's top; colour as the mean of its front.

A pixel's depth is the mean of its front layer (`OrthoParams.front_layer_m`): a pixel that an object deeper
than that layer partly covers reads as object when any of its n points falls on the object, which happens for
an edge covering a uniform share of the pixel with probability n / (n + 1) instead of 1/2. Each edge moves out
by the difference (nothing with one point a pixel, half a pixel with many); the fit takes it back. Relief at
the wall's foot stands on the floor (free-standing furniture) and is not proposed here, nor relief at its head
or ends (the ceiling, the neighbouring wall seen edge on).

An object mounted turned in the wall plane (a box hung askew) is measured in its own frame: the turn is its
relief's principal axis (its least-area rectangle's, `cv2.minAreaRect`, when square), the images are turned
back about its centre, and the edges are fitted there as for a level one; the turned box is kept when it
overlaps the relief better than the level one (a level object's ragged or partly hidden relief has a least-area
rectangle at any angle). A turn smaller than moves the far end of its longer side by `_TURN_PX` pixels is
noise of that fit (and changes the box by less than a pixel): such an object is level.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.depth import protrusion
from pipeline.geometry import WallFrame
from pipeline.models import UNKNOWN, Detection, UnknownParams
from pipeline.recognition import Box, box_area, crop, expand, intersection
from pipeline.wallimages import WallImage

FRONT_LAYER_MM = 12.0
"""`OrthoParams.front_layer_m` by default, mm: objects deeper than this have their edge pixels read as object."""
_CORE = 0.2
"""Share of an object cut off each end before its edge lines are fitted: corners and bevels bend them."""
_TURN_PX = 2.0
"""A turn counts when it lifts one end of the object's longer side this many pixels over the other."""
_ELONGATED = 1.5
"""Variance along the principal axis over that across (a 3 : 2 box has 2.25): its axis gives the turn."""


@dataclass(frozen=True)
class MeasuredBox:
    """An object standing proud of a wall, fitted as a box, in pixels of the orthoimage."""

    centre: tuple[float, float]
    """(column, row), fractional pixels (pixel k spans [k, k + 1))."""
    width_px: float
    height_px: float
    """Along its own axes: level, the orthoimage's columns and rows."""
    roll_deg: float
    """Its turn in the wall plane, counter-clockwise as seen from the room (width axis from u toward v), degrees
    in (−45, 45]; 0 for a level object."""
    depth_mm: float
    """Protrusion of its top from the wall plane."""
    colour: tuple[int, int, int]
    """Mean RGB of its front."""
    fill: float
    """Share of the fitted box the relief fills (1 for a box-shaped object)."""


def find_unknowns(
    relief_mm: np.ndarray,
    rgb: np.ndarray,
    count: np.ndarray,
    seen: np.ndarray,
    claimed: Sequence[Box],
    *,
    pixel_size_m: float,
    params: UnknownParams,
    library_sizes_mm: Sequence[tuple[float, float, float]] = (),
    front_layer_mm: float = FRONT_LAYER_MM,
) -> list[MeasuredBox]:
    """The objects standing proud of a wall that no library detection claims, each measured as a box.

    Args:
        relief_mm: (H, W) float32 protrusion of the visible wall, mm (`pipeline.depth.protrusion`).
        rgb: (H, W, 3) uint8 normalised colour of the same wall.
        count: (H, W) points per pixel (the edge correction of the module docstring depends on it).
        seen: (H, W) bool, observed or pinhole-filled (`WallImage.valid`): only the rest can be a shadow. Not
            `count > 0`: far from the scanner most pixels hold no point and are filled from their neighbours.
        claimed: pixel boxes (x0, y0, x1, y1) of the wall's library detections.
        pixel_size_m: of the orthoimage, metres.
        params: protrusion, size, floor and overlap thresholds.
        library_sizes_mm: (width, height, depth) of each library object: a box of one's size is that object.
        front_layer_mm: the orthoimage's front layer (see the module docstring).

    Returns the measured boxes, largest first. Raises ValueError when the images disagree in shape.
    """
    if relief_mm.ndim != 2 or rgb.shape[:2] != relief_mm.shape or count.shape != relief_mm.shape \
            or seen.shape != relief_mm.shape:
        raise ValueError(f"relief {relief_mm.shape}, colour {rgb.shape}, count {count.shape} and seen "
                         f"{seen.shape} must be one (H, W) image")
    if relief_mm.size == 0:
        return []
    smooth = cv2.medianBlur(relief_mm.astype(np.float32), 5)
    threshold = max(params.min_protrusion_mm, 3 * _noise_mm(smooth))
    raised = cv2.morphologyEx((smooth > threshold).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    px_mm = pixel_size_m * 1000
    shape, gap = relief_mm.shape, params.edge_gap_m / pixel_size_m
    bridged = _bridged(raised, ~seen.astype(bool), int(round(params.hidden_gap_m / pixel_size_m)))
    _, labels, components, _ = cv2.connectedComponentsWithStats(bridged, connectivity=8)
    # a bridge that joins an object to what stands on the floor, runs too far or reaches a library detection's
    # relief is undone: the pieces stay apart (only regions holding a bridge can change)
    undone = []
    for k in np.unique(labels[bridged > raised]).tolist():
        x, y, w, h, _ = components[k].tolist()
        region: Box = (x, y, x + w, y + h)
        if not _clear_of_edges(region, shape, gap) or max(w, h) * pixel_size_m > params.max_size_m \
                or _claimed(region, labels[y : y + h, x : x + w] == k, claimed, params.claimed_share):
            undone.append(k)
    if undone:
        bridged = np.where(np.isin(labels, undone), raised, bridged).astype(np.uint8)
        _, labels, components, _ = cv2.connectedComponentsWithStats(bridged, connectivity=8)
    labels[raised == 0] = 0  # a shadow joins an object's pieces but is no part of its relief
    found = []
    for index in np.argsort(-components[1:, cv2.CC_STAT_AREA]) + 1:
        x, y, w, h, area = (int(v) for v in components[index])
        if max(w, h) * px_mm < params.min_size_mm or min(w, h) * px_mm < params.min_side_mm:
            continue
        if max(w, h) * pixel_size_m > params.max_size_m or not _clear_of_edges((x, y, x + w, y + h), shape, gap):
            continue
        box: Box = (x, y, x + w, y + h)
        mask = labels[y : y + h, x : x + w] == index
        area = int(mask.sum())
        if _claimed(box, mask, claimed, params.claimed_share):
            continue
        measured = _measure(relief_mm, smooth, rgb, count, box, mask, area, front_layer_mm)
        roll = _roll_deg(mask)
        if roll != 0.0:  # a level object's ragged relief has a least-area rectangle at any angle: keep the better
            turned = _measure_turned(relief_mm, smooth, rgb, count, labels == index, box, roll, front_layer_mm)
            window = expand(box, 4, 4, relief_mm.shape)
            relief_mask = crop(labels, window) == index
            if _overlap(turned, relief_mask, window) > _overlap(measured, relief_mask, window):
                measured = turned
        size_mm = (measured.width_px * px_mm, measured.height_px * px_mm, measured.depth_mm)
        if max(size_mm[:2]) < params.min_size_mm or min(size_mm[:2]) < params.min_side_mm:
            continue  # the relief's ragged outline passed, the box fitted to its edges does not
        if size_mm[2] > params.max_depth_ratio * min(size_mm[:2]):
            continue
        if any(_same_size(size_mm, library, params) for library in library_sizes_mm):
            continue
        found.append(measured)
    return found


def unknown_detections(image: WallImage, claimed: Sequence[Detection], params: UnknownParams, *,
                       library_sizes_mm: Sequence[tuple[float, float, float]] = ()) -> list[Detection]:
    """`find_unknowns` on one wall's orthoimage, as `unknown` detections (DESIGN.md §4.4).

    Args:
        image: the wall's orthoimage.
        claimed: the wall's library detections (metres in its frame); relief under them is theirs.
        params: as `find_unknowns`.
        library_sizes_mm: as `find_unknowns`.

    Returns one detection per object, status `proposed`, with its measured `width`, `height`, `depth` (m)
    and `colour`; `score` is the share of its box the relief fills.
    """
    pixel = image.pixel_size_m
    rows = image.rgb.shape[0]
    boxes = [_pixel_box(d, pixel, rows) for d in claimed]
    measured = find_unknowns(protrusion(image.depth_mm, image.visible), image.rgb, image.count, image.valid,
                             boxes, pixel_size_m=pixel, params=params, library_sizes_mm=library_sizes_mm)
    return [_detection(image, box, pixel) for box in measured]


def _same_size(size_mm: tuple[float, float, float], library_mm: tuple[float, float, float],
               params: UnknownParams) -> bool:
    """Whether a measured box is a library object's size: width and height no larger than its by more than
    `library_size_mm` (or the share `library_size`) and at least 40 % of it (part may be hidden, as depth
    recognition allows), depth within `library_depth_mm` (or `library_depth`)."""
    for measured, size in zip(size_mm[:2], library_mm[:2]):
        if not 0.4 * size <= measured <= size + max(params.library_size_mm, params.library_size * size):
            return False
    return abs(size_mm[2] - library_mm[2]) <= max(params.library_depth_mm, params.library_depth * library_mm[2])


def _clear_of_edges(box: Box, shape: tuple[int, ...], gap: float) -> bool:
    """Whether the relief keeps `gap` pixels from every side of the wall: at the foot it stands on the floor, at
    the head it is the ceiling's edge, at either end the neighbouring wall's objects seen edge on."""
    return box[0] > gap and box[1] > gap and box[2] < shape[1] - gap and box[3] < shape[0] - gap


def _noise_mm(smooth: np.ndarray) -> float:
    """The wall's own depth noise, robustly (as `pipeline.depth` estimates it): relief ≥ 0, so its median is
    ~0.67 σ."""
    flat = smooth[(smooth > 0) & (smooth < 10)]
    return 1.4826 * float(np.median(flat)) if flat.size else 1.0


def _claimed(box: Box, mask: np.ndarray, claimed: Sequence[Box], share: float) -> bool:
    """Whether the relief covers `share` of some library detection's box (or the detection covers the relief's
    box): then the relief is that detection's object."""
    for other in claimed:
        shared = intersection(box, other)
        if shared == 0:
            continue
        x0, y0 = max(box[0], other[0]) - box[0], max(box[1], other[1]) - box[1]
        x1, y1 = min(box[2], other[2]) - box[0], min(box[3], other[3]) - box[1]
        covered = int(mask[y0:y1, x0:x1].sum())
        if covered >= share * box_area(other) or covered >= share * int(mask.sum()):
            return True
    return False


def _bridged(raised: np.ndarray, hidden: np.ndarray, gap_px: int) -> np.ndarray:
    """`raised` (uint8) with the unseen pixels between its pieces less than `gap_px` apart along a row filled:
    one object behind a leg's (upright) shadow is one region. Only along rows: the shadow an object casts below
    itself would join it to the relief at the wall's foot, and it would stand on the floor."""
    if gap_px < 2:
        return raised
    closed = cv2.morphologyEx(raised, cv2.MORPH_CLOSE, np.ones((1, gap_px), np.uint8))
    return np.where(hidden, closed, raised).astype(np.uint8)


def _overlap(box: MeasuredBox, mask: np.ndarray, window: Box) -> float:
    """Intersection over union of the fitted box, drawn turned, and the relief `mask` of the orthoimage's
    `window`: how well the box covers what stands proud (a level box through a turned one's middle does not)."""
    turn = np.radians(box.roll_deg)
    across = np.array([np.cos(turn), -np.sin(turn)]) * box.width_px / 2  # rows run down: v up is −row
    over = np.array([-np.sin(turn), -np.cos(turn)]) * box.height_px / 2
    centre = np.array(box.centre) - (window[0], window[1]) - 0.5  # cv2 puts pixel k's centre at k
    corners = np.stack([centre - across - over, centre + across - over, centre + across + over,
                        centre - across + over])
    drawn = np.zeros(mask.shape, np.uint8)
    cv2.fillPoly(drawn, [np.round(corners * 16).astype(np.int32)], 1, shift=4)
    inside = drawn > 0
    return float((inside & mask).sum()) / max(float((inside | mask).sum()), 1.0)


def _roll_deg(mask: np.ndarray) -> float:
    """The relief's turn (`MeasuredBox.roll_deg`): of its principal axis when it is elongated (second moments
    average over every pixel, finer than a pixel), else of its least-area rectangle; 0 when within the fit's noise
    (`_TURN_PX` over the longer side)."""
    corners = cv2.boxPoints(cv2.minAreaRect(_row_ends(mask)))
    side = corners[1] - corners[0]
    angle = float(np.degrees(np.arctan2(side[1], side[0])))
    moments = cv2.moments(mask.astype(np.uint8), binaryImage=True)  # central: the covariance times the area
    spread, axes = np.linalg.eigh(np.array([[moments["mu20"], -moments["mu11"]], [-moments["mu11"], moments["mu02"]]]))
    if spread[1] >= _ELONGATED * spread[0]:
        angle = float(np.degrees(np.arctan2(axes[1, 1], axes[0, 1])))
    roll = (angle + 45.0) % 90.0 - 45.0  # the side nearest the horizontal is the width
    roll = 45.0 if roll == -45.0 else roll
    longer = float(max(np.linalg.norm(corners[1] - corners[0]), np.linalg.norm(corners[2] - corners[1])))
    return roll if abs(np.sin(np.radians(roll))) * longer >= _TURN_PX else 0.0


def _row_ends(mask: np.ndarray) -> np.ndarray:
    """(n, 2) float32 the first and last pixel of each row of `mask` as (column, −row), as `_roll_deg` takes its
    points: their convex hull is every pixel's, so their least-area rectangle is too, for a fiftieth of the
    points of a large relief."""
    filled = np.flatnonzero(mask.any(axis=1))
    first = mask[filled].argmax(axis=1)
    last = mask.shape[1] - 1 - mask[filled, ::-1].argmax(axis=1)
    return np.column_stack([np.concatenate([first, last]), -np.concatenate([filled, filled])]).astype(np.float32)


def _measure_turned(relief: np.ndarray, smooth: np.ndarray, rgb: np.ndarray, count: np.ndarray, mask: np.ndarray,
                    box: Box, roll_deg: float, front_layer_mm: float) -> MeasuredBox:
    """`_measure` in the object's own frame: each image turned back by `roll_deg` about the relief box's centre
    into a window that holds the whole object, measured there, the centre turned forward again."""
    pivot = ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
    reach = int(np.ceil(np.hypot(box[2] - box[0], box[3] - box[1]) / 2)) + 4
    # cv2's positive angle turns an image counter-clockwise as displayed (row 0 on top, as seen): turn it back
    back = cv2.getRotationMatrix2D(pivot, -roll_deg, 1.0)
    back[:, 2] += np.array([reach - pivot[0], reach - pivot[1]])
    size = (2 * reach, 2 * reach)

    def turned(image: np.ndarray, nearest: bool = False) -> np.ndarray:
        flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        return cv2.warpAffine(image, back, size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    local_mask = turned(mask.astype(np.uint8), nearest=True) > 0
    x, y, w, h = cv2.boundingRect(local_mask.astype(np.uint8))
    local = _measure(turned(relief.astype(np.float32)), turned(smooth), turned(rgb),
                     turned(count.astype(np.float32), nearest=True), (x, y, x + w, y + h),
                     local_mask[y : y + h, x : x + w], int(local_mask.sum()), front_layer_mm)
    # back to the orthoimage by the inverse turn; cv2 puts pixel k's centre at k, a measured box at k + 1/2
    column, row = local.centre
    centre = cv2.invertAffineTransform(back) @ np.array([column - 0.5, row - 0.5, 1.0]) + 0.5
    return MeasuredBox((float(centre[0]), float(centre[1])), local.width_px, local.height_px, roll_deg,
                       local.depth_mm, local.colour, local.fill)


def _measure(relief: np.ndarray, smooth: np.ndarray, rgb: np.ndarray, count: np.ndarray, box: Box,
             mask: np.ndarray, area: int, front_layer_mm: float) -> MeasuredBox:
    x0, y0, x1, y1 = box
    core = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    inside = core if core.sum() >= 4 else mask
    top = smooth[y0:y1, x0:x1][inside]
    depth_mm = float(np.percentile(top, 95))
    half = 0.5 * float(np.median(top))
    window = expand(box, 3, 3, relief.shape)
    patch = crop(relief, window)
    rows = _core_range(y0 - window[1], y1 - window[1])
    columns = _core_range(x0 - window[0], x1 - window[0])
    left, right = _edges(patch[rows], half)
    upper, lower = _edges(patch[:, columns].T, half)
    if depth_mm > front_layer_mm:  # edge pixels read as object when any of their points is on it
        seen = count[y0:y1, x0:x1][mask]
        points = float(np.median(seen[seen > 0])) if (seen > 0).any() else 1.0
        shift = points / (points + 1) - 0.5
        left, right, upper, lower = left + shift, right - shift, upper + shift, lower - shift
    left, right = (left, right) if right > left else (float(x0 - window[0]), float(x1 - window[0]))
    upper, lower = (upper, lower) if lower > upper else (float(y0 - window[1]), float(y1 - window[1]))
    colour = rgb[y0:y1, x0:x1][inside].reshape(-1, 3).mean(axis=0)
    fill = min(1.0, area / max((right - left) * (lower - upper), 1.0))
    centre = (window[0] + (left + right) / 2, window[1] + (upper + lower) / 2)
    return MeasuredBox(centre, right - left, lower - upper, 0.0, depth_mm,
                       (int(round(colour[0])), int(round(colour[1])), int(round(colour[2]))), fill)


def _core_range(start: int, stop: int) -> slice:
    """The middle of [start, stop) with `_CORE` cut off each end (at least one index)."""
    cut = int((stop - start) * _CORE)
    return slice(start + cut, max(stop - cut, start + cut + 1))


def _edges(profiles: np.ndarray, level: float) -> tuple[float, float]:
    """Mean over the rows of `profiles` (k, n) of the first and last crossing of `level` (the furthest tenth
    each way left out), fractional positions where pixel j spans [j, j + 1): a straight edge line's position
    (the crane seed's lines). A mean, not a median: each row's crossing is nearly a whole pixel, and only their
    mean has the edge's sub-pixel position."""
    above = profiles > level
    has = above.any(axis=1)
    if not has.any():
        return 0.0, 0.0
    profiles, above = profiles[has], above[has]
    n = profiles.shape[1]
    rows = np.arange(len(profiles))
    first = above.argmax(axis=1)
    last = n - 1 - above[:, ::-1].argmax(axis=1)
    return (_trimmed_mean(_crossing(profiles, rows, first, -1, level)),
            _trimmed_mean(_crossing(profiles, rows, last, +1, level)))


def _trimmed_mean(values: np.ndarray, cut: float = 0.1) -> float:
    """The mean without the lowest and highest `cut` of the values (as `scipy.stats.trim_mean`, whose argument
    checks cost more than the sum over a few dozen rows)."""
    drop = int(cut * len(values))
    return float(np.sort(values)[drop : len(values) - drop].mean())


def _crossing(profiles: np.ndarray, rows: np.ndarray, inner: np.ndarray, step: int, level: float) -> np.ndarray:
    """Where the profile falls through `level` between pixel `inner` (above) and its neighbour `inner + step`,
    interpolated linearly between their centres; the outer pixel edge when the neighbour is off the profile."""
    outer = inner + step
    edge = np.where(step < 0, inner, inner + 1).astype(np.float64)
    ok = (outer >= 0) & (outer < profiles.shape[1])
    outer = np.clip(outer, 0, profiles.shape[1] - 1)
    high = profiles[rows, inner].astype(np.float64)
    low = profiles[rows, outer].astype(np.float64)
    fraction = np.clip((high - level) / np.maximum(high - low, 1e-6), 0.0, 1.0)
    position = inner + 0.5 + step * fraction
    return np.where(ok, position, edge)


def _pixel_box(detection: Detection, pixel_size_m: float, rows: int) -> Box:
    """A detection's rectangle in pixels of its wall's orthoimage (v up, rows down)."""
    x0 = int(np.floor((detection.u - detection.width / 2) / pixel_size_m))
    x1 = int(np.ceil((detection.u + detection.width / 2) / pixel_size_m))
    y0 = int(np.floor(rows - (detection.v + detection.height / 2) / pixel_size_m))
    y1 = int(np.ceil(rows - (detection.v - detection.height / 2) / pixel_size_m))
    return (x0, y0, x1, y1)


def _detection(image: WallImage, box: MeasuredBox, pixel_size_m: float) -> Detection:
    record = image.record
    column, row = box.centre
    u = column * pixel_size_m
    v = (image.rgb.shape[0] - row) * pixel_size_m
    centre = WallFrame.from_wall(record).to_world(u, v)
    key = f"{record.id}|{UNKNOWN}|{u:.3f}|{v:.3f}"
    return Detection(
        id="d-" + hashlib.sha1(key.encode()).hexdigest()[:10],
        type=UNKNOWN,
        wall=record.id,
        center=(round(float(centre[0]), 6), round(float(centre[1]), 6), round(float(centre[2]), 6)),
        u=round(u, 4),
        v=round(v, 4),
        width=round(box.width_px * pixel_size_m, 4),
        height=round(box.height_px * pixel_size_m, 4),
        roll_deg=round(box.roll_deg, 2),
        depth=round(box.depth_mm / 1000, 4),
        colour=box.colour,
        score=round(box.fill, 4),
        alpha=0.5,
        source="depth",
        storey=record.storey,
        room=record.room,
    )
