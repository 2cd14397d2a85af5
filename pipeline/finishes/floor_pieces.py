"""A storey's floor imaged and classified in square pieces (issue 11), so that no process holds more than one
piece's points, image and pixel planes whatever the storey's area, and the pieces run as tasks on a cluster.

A piece answers for a rectangle of the storey's floor image on the cell grid, at most `PIECE_CELLS` cells a side
(the storey's rows and columns of cells split into equal runs), and images it with `margin_cells` around it
(within the storey's image): the widest neighbourhood any cell descriptor sees, so the piece's cells are
described exactly as the whole image describes them. One descriptor is not local: the relative value and chroma
are taken against the median over the whole image's seen cells (`features.colour_medians`). So a storey takes
two passes over its pieces, and images each piece once: the first images it with its margin, describes it and
sends back its seen cells' value and chroma (12 bytes a cell), whose medians are the storey's, with the
descriptors of the cells the forest will take (a quarter of them at stride 2: between the passes the storey's
are held, 280 bytes each, as its cell grid is) and its seen pixels; the second
takes those descriptors' relative columns against the storey's medians (`features.with_medians`) and sends back
the cells' class probabilities. The fusion, the small regions and the connected regions then work on the storey's
whole cell grid (`classify.cell_regions`): labels and probabilities, a fraction of the pixels' memory. The result
is the one-piece result, cell for cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.box_read import BoxRead
from pipeline.finishes.classify import classified_cells
from pipeline.finishes.features import (
    COLOUR_NAMES,
    FLOOR_NAMES,
    PATTERN_PITCHES_CM,
    WIDE_CELLS,
    floor_cell_features,
    surface_pixels,
    with_medians,
)
from pipeline.finishes.floor_image import FloorImage, StoreyFloor, floor_shape, image_floor, window_box
from pipeline.finishes.model import FinishClassifier, load_floor_classifier
from pipeline.models import FinishParams, OrthoParams
from pipeline.ortho import Window

PIECE_CELLS = 300
"""At most this many cells a side of a piece (6 m at 2 cm cells): a piece's image with its margin at most ~1,420
pixels square."""
_PATTERN_REACH_PX = 2 * (7 + max(PATTERN_PITCHES_CM))
"""How far the pattern energies see, in image pixels: their 1 cm grid's 15-wide local mean and their longest
pitch's Gabor kernel (`features._pattern_energies`)."""


def margin_cells(cell_px: int, pinhole_px: int) -> int:
    """Cells around a piece that its descriptors see: the widest neighbourhood's half, over the pattern
    energies' reach, plus the next pixel the edges look at and the rasteriser's own reach (`raster_margin_px`),
    rounded up, and two cells to spare."""
    pixels = _PATTERN_REACH_PX + 1 + raster_margin_px(pinhole_px)
    return max(WIDE_CELLS) // 2 + -(-pixels // cell_px) + 2


def raster_margin_px(pinhole_px: int) -> int:
    """Pixels around a window whose points change its pixels: a pinhole's closing (twice its radius) and the
    mean filling it, and the despiking's 3 × 3 neighbourhood."""
    return 2 * pinhole_px + 2


@dataclass(frozen=True)
class Piece:
    """A square of a storey's floor image: the pixels it answers for and the window it images for them."""

    floor: StoreyFloor
    core: Window
    """(row, col, rows, cols) pixels of the storey's image, starting on a cell."""
    shape: tuple[int, int]
    """(H, W) of the storey's whole image."""

    def window(self, margin_px: int) -> Window:
        """The core with `margin_px` around it, within the storey's image; starting on a cell when the margin is
        whole cells."""
        row, col, rows, cols = self.core
        top, left = max(row - margin_px, 0), max(col - margin_px, 0)
        bottom, right = min(row + rows + margin_px, self.shape[0]), min(col + cols + margin_px, self.shape[1])
        return top, left, bottom - top, right - left

    def cells(self, cell_px: int) -> tuple[int, int, int, int]:
        """(row, col, rows, cols) of the storey's cell grid the core holds (its whole cells; the image's last
        partial cells belong to no cell, as in `features.grid_shape`)."""
        row, col, rows, cols = self.core
        return (row // cell_px, col // cell_px, (row + rows) // cell_px - row // cell_px,
                (col + cols) // cell_px - col // cell_px)


def floor_pieces(floor: StoreyFloor, pixel_size_m: float, cell_px: int) -> list[Piece]:
    """The storey's floor image in pieces of at most `PIECE_CELLS` cells a side, row by row: its rows and
    columns of cells each split into as few equal runs as that allows (the last takes the image's partial cell)."""
    shape = floor_shape(floor, pixel_size_m)

    def edges(length: int) -> list[int]:
        cells = length // cell_px
        runs = max(1, -(-cells // PIECE_CELLS))
        step = max(-(-cells // runs), 1) * cell_px
        return [*range(0, step * runs, step), length]

    rows, cols = edges(shape[0]), edges(shape[1])
    return [Piece(floor, (top, left, bottom - top, right - left), shape)
            for top, bottom in zip(rows[:-1], rows[1:]) for left, right in zip(cols[:-1], cols[1:])]


@dataclass(frozen=True)
class PieceTask:
    """One piece of a storey's floor as a task: where its points are read (a `StoreBoxes` on a cluster) and the
    parameters; small, never points."""

    read: BoxRead
    piece: Piece
    ortho: OrthoParams
    params: FinishParams
    gains: np.ndarray | None
    """(S, 3) the scans' colour gains, or None for the colours as scanned."""


@dataclass(frozen=True)
class PieceFeatures:
    """The first pass's answer for a piece: what the medians and the forest need of it, not its image."""

    points: int
    """Points read (with the margin)."""
    surface_px: int
    """Floor surface pixels seen in the core."""
    colours: np.ndarray
    """(n, 3) float32 `COLOUR_NAMES` of the core's seen cells."""
    classified: np.ndarray
    """(h, w) bool the core's cells the forest takes (`classify.classified_cells`)."""
    features: np.ndarray
    """(m, F) float32 `FLOOR_NAMES` of those cells, in row-major order; the relative columns against the
    piece's own medians until `with_medians` takes the storey's."""
    valid: np.ndarray
    """(rows, cols) bool the core's pixels seen."""


@dataclass(frozen=True)
class PieceClasses:
    """One piece of a storey's floor as the second pass's task: its descriptors against the storey's medians."""

    described: PieceFeatures
    medians: tuple[float, float, float]
    """The storey's `colour_medians`."""
    trees: int
    """The forest's trees, when it is fitted where the task runs."""
    classifier: FinishClassifier | None = None
    """The floors' forest; None: `load_floor_classifier` where the task runs."""


@dataclass(frozen=True)
class PieceCells:
    """The second pass's answer for a piece."""

    probabilities: np.ndarray
    """(h, w, K) float32 class probabilities of the core's cells (0 where not classified)."""
    classified: np.ndarray
    """(h, w) bool the core's cells classified."""
    valid: np.ndarray
    """(rows, cols) bool the core's pixels seen."""


def piece_features(task: PieceTask) -> PieceFeatures:
    """The first pass on one piece, its only imaging: its cells described as the whole image describes them
    (but for the relative columns), kept for the cells the forest takes (a quarter of them at stride 2: some
    75 bytes a cell of the core with its seen pixels, where its image with the margin takes ~250), and its seen
    cells' colours for the medians."""
    cell_px = task.params.cell_px
    image, window, points = _image(task, margin_cells(cell_px, task.ortho.pinhole_px) * cell_px)
    first_row, first_col, rows, cols = task.piece.cells(cell_px)
    if image is None:
        return PieceFeatures(0, 0, np.zeros((0, len(COLOUR_NAMES)), np.float32), np.zeros((rows, cols), bool),
                             np.zeros((0, len(FLOOR_NAMES)), np.float32), np.zeros(task.piece.core[2:], bool))
    surface = surface_pixels(image.valid, image.valid, image.depth_mm)
    features, count = floor_cell_features(image.rgb, surface, image.depth_mm, cell_px=cell_px)
    cells = _core_cells(task.piece, window, cell_px)
    core = features[cells]
    column = [FLOOR_NAMES.index(name) for name in COLOUR_NAMES]
    classified = classified_cells(count[cells], params=task.params, first=(first_row, first_col))
    core_pixels = _core_pixels(task.piece, window)
    return PieceFeatures(points, int(surface[core_pixels].sum()), core[count[cells] > 0][:, column],
                         classified, core[classified], image.valid[core_pixels])


def piece_cells(task: PieceClasses) -> PieceCells:
    """The second pass on one piece: its descriptors taken against the storey's medians, and classified."""
    classifier = task.classifier or load_floor_classifier(task.trees)
    described = task.described
    probabilities = np.zeros((*described.classified.shape, len(classifier.palette)), np.float32)
    if len(described.features):
        probabilities[described.classified] = classifier.probabilities(with_medians(described.features,
                                                                                    task.medians))
    return PieceCells(probabilities, described.classified, described.valid)


def _image(task: PieceTask, margin_px: int) -> tuple[FloorImage | None, Window, int]:
    """The piece's window with `margin_px` (whole cells) around it, its floor image (None when no point is in
    it) and the points read for it."""
    window = task.piece.window(margin_px)
    floor, pixel_size_m = task.piece.floor, task.ortho.pixel_size_m
    points = task.read(*window_box(floor, window, pixel_size_m))
    if len(points) == 0:
        return None, window, 0
    image = image_floor(points.xyz, points.rgb, floor, task.ortho, station=points.station, gains=task.gains,
                        window=window)
    return image, window, len(points)


def _core_cells(piece: Piece, window: Window, cell_px: int) -> tuple[slice, slice]:
    """The core's cells in the cell grid of the piece's window (which starts on a cell)."""
    top, left = window[0] // cell_px, window[1] // cell_px
    row, col, rows, cols = piece.cells(cell_px)
    return slice(row - top, row - top + rows), slice(col - left, col - left + cols)


def _core_pixels(piece: Piece, window: Window) -> tuple[slice, slice]:
    """The core's pixels in the piece's window."""
    row, col, rows, cols = piece.core
    return slice(row - window[0], row - window[0] + rows), slice(col - window[1], col - window[1] + cols)
