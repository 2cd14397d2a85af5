"""Rooms of a storey: the closed free spaces of its plan, found from the stations (issue 11).

The plan is a raster of the storey's points in a band just below its ceiling and above door height: walls
reach it, and so do the heads over doors, while furniture and railings do not; a flight of stairs or a beam
that reaches it does not stand through its height, so neither counts as wall. Its empty cells
under a ceiling (or over a floor) the stations saw, split where the walls and door heads are, are the free
spaces; each connected one that holds a station (or
is large and closed) is a room. A door does not join two rooms because its head closes the outline; a
passage open up to the ceiling does (those are one space).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage

from pipeline.building.storeys import StationLevels, Storey, _peak
from pipeline.geometry import rows_where
from pipeline.models import BuildingParams

_COARSE = 4
"""Floors and ceilings are rasterised on cells this many plan cells wide."""


@dataclass
class PlanGrid:
    """A plan raster: cell (row, col) covers x ∈ [x0 + col·cell, …), y ∈ [y0 + row·cell, …)."""

    x0: float
    y0: float
    cell_m: float
    shape: tuple[int, int]

    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row, column (clipped) and whether inside, for points (n, 2+)."""
        col = np.floor((xy[:, 0] - self.x0) / self.cell_m).astype(np.int64)
        row = np.floor((xy[:, 1] - self.y0) / self.cell_m).astype(np.int64)
        inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        return np.clip(row, 0, self.shape[0] - 1), np.clip(col, 0, self.shape[1] - 1), inside

    def lookup(self, mask: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """`mask` at points (n, 2+); False outside the grid."""
        row, col, inside = self.cells(xy)
        return mask[row, col] & inside


@dataclass
class Room:
    id: str
    """"S1-R1"… ("B2-S1-R1"…): storey, then rooms in the order of their first station."""
    storey: str
    grid: PlanGrid
    mask: np.ndarray
    """(H, W) bool on `grid`: the room's free floor with the things standing in it (holes filled)."""
    stations: list[int] = field(default_factory=list)
    floor_z: float | None = None
    ceiling_z: float | None = None

    @property
    def area_m2(self) -> float:
        return float(self.mask.sum()) * self.grid.cell_m**2

    def outline(self) -> np.ndarray:
        """(n, 2) local metres: the room's outer boundary in plan, a closed polygon (cell corners, simplified)."""
        contours, _ = cv2.findContours(self.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return np.zeros((0, 2))
        largest = max(contours, key=cv2.contourArea)
        simple = cv2.approxPolyDP(largest, 1.0, True)[:, 0, :].astype(float)  # (col, row), within a cell
        return np.column_stack([self.grid.x0 + (simple[:, 0] + 0.5) * self.grid.cell_m,
                                self.grid.y0 + (simple[:, 1] + 0.5) * self.grid.cell_m])


def find_rooms(points: np.ndarray, storey: Storey, levels: list[StationLevels], params: BuildingParams
               ) -> tuple[list[Room], list[str]]:
    """The rooms of one storey from the plan points (n, 3) and the stations standing on it."""
    ceiling_z = storey.ceiling_z
    if ceiling_z is None:
        return [], [f"{storey.id}: no ceiling, so no plan to find rooms in"]
    slab = rows_where(points, (points[:, 2] > storey.floor_z - 0.15) & (points[:, 2] < ceiling_z + 0.05))
    if len(slab) < 100:
        return [], [f"{storey.id}: too few points to find rooms ({len(slab):,})"]
    cell = params.cell_m
    # column by column: a reduction down an (n, 2) slice is ~20× slower, for the same values
    low_xy = np.array([slab[:, 0].min(), slab[:, 1].min()]) - 3 * cell
    high_xy = np.array([slab[:, 0].max(), slab[:, 1].max()]) + 3 * cell
    shape = tuple(int(v) for v in np.ceil((high_xy - low_xy) / cell)[::-1])
    grid = PlanGrid(float(low_xy[0]), float(low_xy[1]), cell, (shape[0], shape[1]))
    band_low = min(max(storey.floor_z + params.door_head_m, ceiling_z - params.top_band_m), ceiling_z - 0.25)
    band_top = ceiling_z - 0.08
    top = rows_where(slab, (slab[:, 2] > band_low) & (slab[:, 2] < band_top))
    walls = ndimage.binary_dilation(_standing(top, grid, band_top - band_low), iterations=1)
    inside = ndimage.binary_fill_holes(_seen_across(slab, grid, storey, levels) | walls)  # and what walls enclose
    labels, count = ndimage.label(inside & ~walls)
    members: dict[int, list[int]] = {}
    for k in storey.stations:
        label = _label_at(labels, grid, levels[k].position)
        if label > 0:
            members.setdefault(label, []).append(k)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    floor_cells = np.zeros(grid.shape, bool)
    on_floor = rows_where(slab, np.abs(slab[:, 2] - storey.floor_z) < 0.05)
    floor_row, floor_col, _ = grid.cells(on_floor)
    floor_cells[floor_row, floor_col] = True
    floor_area = ndimage.sum_labels(floor_cells, labels, np.arange(count + 1)) * cell**2
    spaces: list[tuple[np.ndarray, list[int]]] = []
    for label in range(1, count + 1):
        if label in members:
            spaces.extend(_split_at_doors(labels == label, members[label], grid, levels, params))
        elif label not in border and floor_area[label] >= params.min_room_area_m2:
            spaces.append((labels == label, []))
    spaces.sort(key=lambda space: min(space[1], default=len(levels)))
    rooms = []
    for k, (space, stations) in enumerate(spaces):
        room = Room(f"{storey.id}-R{k + 1}", storey.id, grid, ndimage.binary_fill_holes(space), sorted(stations))
        room.floor_z, room.ceiling_z = _room_heights(points, room, storey, levels)
        rooms.append(room)
    warnings = [f"{storey.id}: station {k + 1} stands in no closed room (on a wall?)" for k in storey.stations
                if not any(k in room.stations for room in rooms)]
    return rooms, warnings


STANDING_SHARE = 0.6
"""A plan cell is wall when the points around it span this share of the band's height: a flight of stairs rising
through the band (a riser and a tread within any 15 cm) or a beam's underside does not, so neither cuts a room."""


def _standing(top: np.ndarray, grid: PlanGrid, band_m: float) -> np.ndarray:
    """(H, W) bool: cells of the band's points (n, 3) where something stands through the band's height."""
    row, col, _ = grid.cells(top)
    flat = row * grid.shape[1] + col
    low = np.full(grid.shape[0] * grid.shape[1], np.inf, np.float32)
    high = np.full(grid.shape[0] * grid.shape[1], -np.inf, np.float32)
    np.minimum.at(low, flat, top[:, 2])
    np.maximum.at(high, flat, top[:, 2])
    span = (ndimage.maximum_filter(high.reshape(grid.shape), size=3)
            - ndimage.minimum_filter(low.reshape(grid.shape), size=3))
    occupied = np.zeros(grid.shape, bool)
    occupied[row, col] = True
    return occupied & (span >= STANDING_SHARE * band_m)


def _seen_across(slab: np.ndarray, grid: PlanGrid, storey: Storey, levels: list[StationLevels]) -> np.ndarray:
    """(H, W) bool: cells under a ceiling the stations saw, or over their floor: inside the building.

    Outside there is neither, so a stretch of outer wall that no station saw (behind a tall cupboard) does not
    join a room to the outdoors. Judged on cells `_COARSE` times the plan's (a sparse sample leaves no holes);
    the walls, at the plan's cells, still bound the rooms.
    """
    assert storey.ceiling_z is not None
    heights = {round(storey.ceiling_z, 2)} | {round(c, 2) for k in storey.stations
                                              if (c := levels[k].ceiling_z) is not None}
    surface = np.abs(slab[:, 2] - np.float32(storey.floor_z)) < 0.05
    for height in heights:
        surface |= np.abs(slab[:, 2] - np.float32(height)) < 0.05
    row, col, _ = grid.cells(rows_where(slab, surface))
    coarse = np.zeros((grid.shape[0] // _COARSE + 1, grid.shape[1] // _COARSE + 1), bool)
    coarse[row // _COARSE, col // _COARSE] = True
    coarse = ndimage.binary_closing(coarse, iterations=1, border_value=0)
    return np.repeat(np.repeat(coarse, _COARSE, axis=0), _COARSE, axis=1)[:grid.shape[0], :grid.shape[1]]


def _split_at_doors(space: np.ndarray, stations: list[int], grid: PlanGrid, levels: list[StationLevels],
                    params: BuildingParams) -> list[tuple[np.ndarray, list[int]]]:
    """A free space holding several stations, split where its parts meet through doors with no head.

    The space keeps only its cells further than half a door's width from the walls (a door's neck vanishes);
    the pieces left that hold stations are rooms, and every cell of the space joins the piece nearest it
    within the space. When a station stands where no piece is left (a corridor narrower than a door), the
    space stays whole: a narrow corridor is not a door.
    """
    if len(stations) < 2:
        return [(space, stations)]
    rows, cols = np.nonzero(space)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    crop = np.pad(space[r0:r1, c0:c1], 1)
    clearance = ndimage.distance_transform_edt(crop) * grid.cell_m
    pieces, _ = ndimage.label(clearance > params.door_max_m / 2)
    row, col, _ = grid.cells(np.array([levels[k].position[:2] for k in stations]))
    under = pieces[np.clip(row - r0 + 1, 0, crop.shape[0] - 1), np.clip(col - c0 + 1, 0, crop.shape[1] - 1)]
    if (under == 0).any() or len(set(under.tolist())) < 2:
        return [(space, stations)]
    nearest = _grow(np.where(np.isin(pieces, under), pieces, 0), crop)
    found = []
    for piece in sorted(set(under.tolist())):
        mask = np.zeros_like(space)
        mask[r0:r1, c0:c1] = (nearest == piece)[1:-1, 1:-1]
        found.append((mask & space, [k for k, at in zip(stations, under, strict=True) if at == piece]))
    return found


def _grow(labels: np.ndarray, within: np.ndarray) -> np.ndarray:
    """Each cell of `within` takes the label (> 0) nearest it through `within`: fronts grow one cell a step."""
    labels = labels.copy()
    cross = ndimage.generate_binary_structure(2, 1)
    while True:
        grown = ndimage.grey_dilation(labels, footprint=cross)
        new = within & (labels == 0) & (grown > 0)
        if not new.any():
            return labels
        labels[new] = grown[new]


def _label_at(labels: np.ndarray, grid: PlanGrid, position: np.ndarray, reach_cells: int = 10) -> int:
    """The free-space label under a station, or the nearest one within `reach_cells` (a scanner by a wall)."""
    row, col, inside = grid.cells(position[None, :2])
    if not inside[0]:
        return 0
    r, c = int(row[0]), int(col[0])
    window = labels[max(0, r - reach_cells):r + reach_cells + 1, max(0, c - reach_cells):c + reach_cells + 1]
    if labels[r, c] > 0:
        return int(labels[r, c])
    rows, cols = np.nonzero(window)
    if len(rows) == 0:
        return 0
    nearest = np.argmin((rows - min(r, reach_cells)) ** 2 + (cols - min(c, reach_cells)) ** 2)
    return int(window[rows[nearest], cols[nearest]])


def _room_heights(points: np.ndarray, room: Room, storey: Storey, levels: list[StationLevels]
                  ) -> tuple[float, float | None]:
    """The room's own floor and ceiling: the strongest surfaces over the room near its stations' own.

    Near the storey's when the room has no station: a double-height room keeps its stations' high ceiling.
    """
    inner = ndimage.binary_erosion(room.mask, iterations=2)
    z = points[room.grid.lookup(inner, points), 2]
    floors = [f for k in room.stations if (f := levels[k].floor_z) is not None and abs(f - storey.floor_z) < 0.5]
    ceilings = [c for k in room.stations if (c := levels[k].ceiling_z) is not None]
    floor_guess = float(np.median(floors)) if floors else storey.floor_z
    floor = _peak(z, floor_guess - 0.15, floor_guess + 0.15, highest=False) if storey.floor_seen else None
    ceiling = None
    if ceilings:
        guess = float(np.median(ceilings))
        ceiling = _peak(z, guess - 0.15, guess + 0.15, highest=False)
    elif storey.ceiling_z is not None:
        ceiling = _peak(z, storey.ceiling_z - 0.5, storey.ceiling_z + 0.05, highest=False)
    return (floor_guess if floor is None else floor), (storey.ceiling_z if ceiling is None else ceiling)
