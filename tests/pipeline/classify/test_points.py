"""The raw points' 1- vs 3-gang evidence: at a sparse scan's density, points drawn from one front fit it better
than its look-alike, whatever each station's exposure."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.classify.decide import decide_type
from pipeline.classify.model import load_model
from pipeline.classify.points import PlatePoints, WallPoints, log_likelihoods, residual
from pipeline.consensus import Instance
from pipeline.geometry import WallFrame
from pipeline.library import Template
from pipeline.models import DetectParams, LibraryEntry
from pipeline.recognition import placed
from pipeline.tiles import Points


def _fronts() -> tuple[np.ndarray, np.ndarray]:
    """A 17 px plate with a rocker's dark outline, and the same with two 2 × 2 px side toggles 15 grey levels
    darker (the outline both share is what pins each station's gain)."""
    plain = np.full((17, 17), 220.0, np.float32)
    plain[3:14, 7:10] = 190.0
    plain[4:13, 8] = 220.0
    toggles = plain.copy()
    toggles[7:9, 4:6] -= 15.0
    toggles[7:9, 11:13] -= 15.0
    return plain, toggles


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("truth", [0, 1])
def test_points_of_a_sparse_scan_fit_the_front_they_came_from(seed: int, truth: int) -> None:
    rng = np.random.default_rng(seed)
    fronts = _fronts()
    count = int(0.35 * 17 * 17)  # the corridor end walls' density
    x, y = rng.uniform(0.0, 17.0, count), rng.uniform(0.0, 17.0, count)
    station = rng.integers(0, 2, count)
    column, row = np.minimum(x.astype(int), 16), np.minimum(y.astype(int), 16)
    gain, offset = np.array([0.8, 1.1])[station], np.array([10.0, -20.0])[station]
    grey = gain * fronts[truth][row, column] + offset + rng.normal(0.0, 2.0, count)
    plate = PlatePoints(grey.astype(np.float32), station, x, y)
    fits = [residual(plate, front)[0] for front in fronts]
    assert fits[truth] < fits[1 - truth]


class _Cloud:
    """A tile store's reading of planted points."""

    offset = np.zeros(3)

    def __init__(self, points: Points) -> None:
        self.points = points

    def read_box(self, lo: np.ndarray, hi: np.ndarray) -> Points:
        inside = np.all((self.points.xyz >= lo) & (self.points.xyz <= hi), axis=1)
        p = self.points
        return Points(p.xyz[inside], p.rgb[inside], p.station[inside], p.index[inside])


def _switch(name: str, front: np.ndarray) -> Template:
    depth = np.full((17, 17), 9.0, np.float32)
    depth[[0, -1], :] = depth[:, [0, -1]] = 5.4
    colour = np.repeat(front[:, :, None], 3, axis=2).astype(np.uint8)
    return Template(LibraryEntry(name=name, size_mm=(85.0, 85.0, 9.0)), colour, depth, depth_is_box=False)


def _planted_switch(rng: np.random.Generator, shown: np.ndarray, scanned: np.ndarray, density: float
                    ) -> tuple[Instance, np.ndarray, np.ndarray, np.ndarray, WallPoints]:
    """A switch plate on a wall (its instance as recognised 1-gang, relief, depth, colour), whose orthoimage shows
    the face `shown` and whose raw points, `density` a pixel over the plate and a pixel around, are of the face
    `scanned`, from two stations of different exposure."""
    height, width, (row, column) = 80, 120, (30, 50)
    depth = rng.normal(0.0, 1.0, (height, width)).astype(np.float32)
    depth[row : row + 17, column : column + 17] += _switch("plate", shown).depth_mm
    rgb = np.full((height, width, 3), 235, np.uint8)
    rgb[row : row + 17, column : column + 17] = np.clip(shown + rng.normal(0.0, 2.0, shown.shape), 0, 255)[..., None]
    count = int(density * 21 * 21)
    x, y = rng.uniform(column - 2, column + 19, count), rng.uniform(row - 2, row + 19, count)
    on_plate = (x >= column) & (x < column + 17) & (y >= row) & (y < row + 17)
    face = np.where(on_plate, scanned[np.clip(y.astype(int) - row, 0, 16), np.clip(x.astype(int) - column, 0, 16)],
                    235.0)
    station = rng.integers(0, 2, count)
    grey = np.clip(np.array([0.8, 1.1])[station] * face + np.array([10.0, -20.0])[station]
                   + rng.normal(0.0, 2.0, count), 0, 255)
    frame = WallFrame(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0, -1.0, 0]))
    xyz = frame.to_world(x * 0.005, (height - y) * 0.005, np.full(count, 0.009)).astype(np.float32)
    cloud = _Cloud(Points(xyz, np.repeat(grey.astype(np.uint8)[:, None], 3, axis=1), station.astype(np.uint16),
                          np.arange(count, dtype=np.uint64)))
    instance = Instance("switch_1gang", (column + 8.5, row + 8.5), (column, row, column + 17, row + 17), 0.95, None,
                        0.5)
    return instance, np.clip(depth, 0, None), depth, rgb, WallPoints(cloud, frame, height, 0.005)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_sparse_3gang_switch_typed_1gang_on_the_orthoimage_is_typed_right_with_the_raw_points(seed: int) -> None:
    plain, toggles = _fronts()
    one, three = _switch("switch_1gang", plain), _switch("switch_3gang", toggles)
    # a sparse wall's orthoimage fills the toggles' pixels from the plate around them: a plain face
    instance, relief, depth, rgb, points = _planted_switch(np.random.default_rng(seed), plain, toggles, 0.4)
    kept = decide_type(instance, relief, depth, rgb, [one, three], load_model(), DetectParams())
    told = decide_type(instance, relief, depth, rgb, [one, three], load_model(), DetectParams(), points=points)
    assert kept.type == "switch_1gang"
    assert told.type == "switch_3gang"


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_a_few_points_leaning_weakly_to_a_look_alike_give_a_doubtful_score_not_a_confident_one(seed: int) -> None:
    """A 1-gang product whose face carries a faint print where the 3-gang's toggles are (a third of their
    contrast: the product is neither drawing), seen by 0.2 points a pixel: the points lean to the 3-gang by what
    the drawings' error explains. Weighed as the corridors alone had it (2.21), that lean typed the switch 3-gang
    at 0.97–1.0, as seed 83's 1-gang switch of the typing benchmark at 0.999; a wrong type from so weak a vote
    must come out doubtful, to be reviewed early."""
    plain, toggles = _fronts()
    one, three = _switch("switch_1gang", plain), _switch("switch_3gang", toggles)
    printed = plain + (toggles - plain) / 3
    instance, relief, depth, rgb, points = _planted_switch(np.random.default_rng(seed), printed, printed, 0.2)
    ratio = np.diff(log_likelihoods(points.near(placed(instance.centre, plain.shape)), [plain, toggles]))[0]
    assert 0.0 < ratio < 2.0  # a weak lean the wrong way, Gaussian odds under 8 : 1
    kept = decide_type(instance, relief, depth, rgb, [one, three], load_model(), DetectParams())
    told = decide_type(instance, relief, depth, rgb, [one, three], load_model(), DetectParams(), points=points)
    assert kept.type == "switch_1gang"
    assert told.type == "switch_1gang" or told.score < 0.9, told.score
