"""Training cells for the finish classifier, from labelled regions of example buildings.

    python -m pipeline.finishes.train OUT.npz PROJECT [PROJECT ...]
    python -m pipeline.finishes.train --floors OUT.npz PROJECT|IMAGES.npz [...]
    python -m pipeline.finishes.train --floor-images IMAGES.npz PROJECT

Each PROJECT is a generated building (`asis example --building`) of a *training* seed whose walls are cached
(`asis walls`); its `walls_truth.json` gives every face's finish regions. A cell is a sample when its 4 × 4
pixels and its neighbourhood (the widest context window) all lie in one true finish, nothing hangs on its
pixels, and enough of its surface was seen. At most
`PER_CLASS` cells per finish and project are kept, drawn at random (a fixed seed), so rare finishes (glass)
weigh as much as common ones (plaster); each wall's cells are also taken with the colour noise of a dimmer room
(`noisier`) under other light and tints (`augment`), so the forest learns textures rather than the few paints
and lamps of the training seeds. With `--floors` the cells are those of each storey's floor image
(`pipeline.finishes.floors`), labelled by the truth rooms' floor regions, for the floors' own forest; a
project's labelled floor images may be kept (`--floor-images`) and given in its place, with the same cells.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from pipeline.box_read import StoreBoxes
from pipeline.evaluate_finishes import image_extent, paired_faces, storey_rooms, truth_finish_image, truth_floor_image
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES
from pipeline.finishes.features import (
    CONTEXT_CELLS,
    FLOOR_NAMES,
    NAMES,
    Describe,
    cell_features,
    floor_cell_features,
    grid_shape,
    surface_pixels,
)
from pipeline.finishes.floor_image import StoreyFloor
from pipeline.finishes.floors import FloorImage, floor_images
from pipeline.models import BuildingTruth, FinishParams
from pipeline.project import Project, open_project
from pipeline.tiles import project_store
from pipeline.wallcache import cache_folder, cached_wall_set, wall_gains
from pipeline.wallimages import WallImage, WallSet

PER_CLASS = 2500
AUGMENTED_COPIES = 3
"""Each wall's cells are also taken this many times under another light and paint (`augment`)."""
VALUE_GAIN = (0.75, 1.3)
CHROMA_SHIFT = 0.1
POINT_NOISE = (1.0, 5.0)
"""Colour noise added per point (0–255 levels, a pixel gets it divided by √points), as a dimmer room shows."""


Imaged = TypeVar("Imaged", WallImage, FloorImage)


def noisier(image: Imaged, rng: np.random.Generator) -> Imaged:
    """The wall's normalised colour as a dimmer room would give it.

    The scanner's colour noise is absolute, and the orthoimage's normalisation flattens light, so a dim room's
    paint comes out as noisy as a mottled finish. Without this the forest, taught on a few well-lit training
    buildings, called a dim room's plaster and wallpaper concrete.
    """
    sigma = rng.uniform(*POINT_NOISE) / np.sqrt(np.maximum(image.count, 1).astype(np.float32))
    noise = rng.standard_normal(image.rgb.shape).astype(np.float32) * sigma[..., None]
    rgb = np.clip(image.rgb.astype(np.float32) + noise, 0, 255).astype(np.uint8)
    return dataclasses.replace(image, rgb=rgb)


def augment(features: np.ndarray, rng: np.random.Generator, names: tuple[str, ...] = NAMES,
            chroma_shift: float = CHROMA_SHIFT, *, any_hue: bool = False, any_tone: bool = False,
            any_direction: bool = False) -> np.ndarray:
    """One wall's cell descriptors as if lit `VALUE_GAIN` brighter or darker and tinted by up to `CHROMA_SHIFT`.

    A few training buildings hold a few paints and tile colours under a few lamps; without this the forest
    learns that a bluish grey of one seed is tiles, and calls another seed's pale blue paint tiles. Brightness
    scales the value means (spreads and edges are relative to brightness already), a tint shifts the chroma means
    and the saturation with them; the wall-relative descriptors do not change, which is what they are for.
    With `any_hue` each cell's hue is also turned by a random angle (its own chroma, its contexts' and its
    difference from the image's median alike; saturation stays), so the forest may not tell finishes by hue at
    all (`FLOOR_ANY_HUE`). With `any_tone` each cell's brightness (its value means, the storey-relative one too)
    and its saturation (with the chroma) are also scaled by their own random factors (`FLOOR_TONE_GAIN`,
    `FLOOR_SATURATION_GAIN`). With `any_direction` half the cells, at random, have their u and v descriptors
    swapped, as if the floor were turned by 90°: a floor's planks may run either way, and the training rooms'
    mostly ran along y (seed 6's pale parquet along x was read as tiles).
    """
    out = features.copy()
    gain = float(rng.uniform(*VALUE_GAIN))
    shift = rng.uniform(-chroma_shift, chroma_shift, 2)
    index = {name: k for k, name in enumerate(names)}
    for name, k in index.items():
        stem = name.rsplit("_", 1)[0] if name[-1].isdigit() else name
        if stem == "value":  # texture descriptors are relative to brightness already
            out[:, k] *= gain
    sizes = [name.rsplit("_", 1)[1] for name in names if name.startswith("chroma_a_") and name[-1].isdigit()]
    for suffix in ("", *[f"_{size}" for size in sizes]):
        a, b, sat = index[f"chroma_a{suffix}"], index[f"chroma_b{suffix}"], index[f"saturation{suffix}"]
        before = np.hypot(out[:, a], out[:, b])
        out[:, a] += shift[0]
        out[:, b] += shift[1]
        out[:, sat] = np.maximum(out[:, sat] + np.hypot(out[:, a], out[:, b]) - before, 0.0)
    if any_hue:
        turn = rng.uniform(-np.pi, np.pi, len(out))
        cos, sin = np.cos(turn), np.sin(turn)
        for suffix in ("", *[f"_{size}" for size in sizes], "_rel"):
            a, b = index[f"chroma_a{suffix}"], index[f"chroma_b{suffix}"]
            out[:, a], out[:, b] = cos * out[:, a] - sin * out[:, b], sin * out[:, a] + cos * out[:, b]
    if any_tone:
        tone = rng.uniform(*FLOOR_TONE_GAIN, len(out))
        colourful = rng.uniform(*FLOOR_SATURATION_GAIN, len(out))
        for name, k in index.items():
            stem = name.rsplit("_", 1)[0] if name[-1].isdigit() or name.endswith("_rel") else name
            if stem == "value":
                out[:, k] *= tone
            elif stem in ("saturation", "chroma_a", "chroma_b"):
                out[:, k] *= colourful
    if any_direction:
        turned = rng.random(len(out)) < 0.5
        for u, v in direction_pairs(names):
            out[turned, u], out[turned, v] = out[turned, v], out[turned, u]
    return out


def direction_pairs(names: tuple[str, ...]) -> list[tuple[int, int]]:
    """Column pairs of the descriptors along u and along v (`edge_u_7` and `edge_v_7`, ...)."""
    index = {name: k for k, name in enumerate(names)}
    pairs = []
    for name, k in index.items():
        parts = name.split("_")
        if "u" in parts:
            partner = "_".join("v" if part == "u" else part for part in parts)
            pairs.append((k, index[partner]))
    return pairs


def _labelled_project(folder: Path) -> tuple[Project, WallSet, BuildingTruth]:
    """A generated building project with its walls cached, and its truth."""
    project = open_project(folder)
    wall_set = cached_wall_set(project)
    if wall_set is None:
        raise SystemExit(f"{folder}: walls are not cached; run `asis walls {folder}` first")
    return project, wall_set, BuildingTruth.model_validate_json((folder / "walls_truth.json").read_text())


def project_cells(folder: Path, *, params: FinishParams | None = None, per_class: int = PER_CLASS,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, F) descriptors and (n,) finish indices (0-based) of a building project's labelled cells."""
    params = params or FinishParams()
    project, wall_set, truth = _labelled_project(folder)
    records = [record.contract() for record in wall_set.records()]
    pairs = paired_faces(records, truth.faces)
    pixel = project.record.ortho.pixel_size_m
    augmenter = np.random.default_rng([seed, 1])
    features, labels = [], []
    for image, record in zip(wall_set.images, records):
        face = pairs.get(record["id"])
        if face is None or not face.finishes:
            continue
        classes, covered = truth_finish_image(record, face, image.valid.shape, pixel)
        found, known = labelled_cells(image, classes, covered, params)
        features.append(found)
        labels.append(known)
        for _ in range(AUGMENTED_COPIES):
            found, known = labelled_cells(noisier(image, augmenter), classes, covered, params)
            features.append(augment(found, augmenter))
            labels.append(known)
    return _balanced(features, labels, len(FINISHES), per_class, seed)


def _balanced(features: list[np.ndarray], labels: list[np.ndarray], kinds: int, per_class: int, seed: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """At most `per_class` cells of each of `kinds` finishes, drawn at random (a fixed seed)."""
    if not features:
        return np.zeros((0, len(NAMES)), np.float32), np.zeros(0, np.int64)
    all_features, all_labels = np.concatenate(features), np.concatenate(labels)
    rng = np.random.default_rng(seed)
    keep = []
    for k in range(kinds):
        rows = np.flatnonzero(all_labels == k)
        keep.append(rng.choice(rows, min(per_class, len(rows)), replace=False) if len(rows) else rows)
    chosen = np.sort(np.concatenate(keep))
    return all_features[chosen], all_labels[chosen]


FLOOR_CHROMA_SHIFT = 0.35
"""Floors' tints vary more: terracotta tiles and beige vinyl share parquet's hues, so the floor forest is taught
wider tints to make it read their texture rather than their colour."""
FLOOR_ANY_HUE = True
"""Floor cells' copies are also taken in any hue (`augment`): a room's floor is one finish in one colour, so a
few training buildings teach the forest their few colours per finish (a brown carpet, terracotta tiles read as
parquet); turned to any hue it must tell them by texture (planks, grout grid, fibres) and by value and
saturation."""
FLOOR_TONE_GAIN = (0.7, 1.4)
FLOOR_SATURATION_GAIN = (0.7, 1.3)
"""Floor cells' copies are each also this many times as bright and as saturated (`augment`'s `any_tone`): a
few training buildings draw a few tones per finish, and the forest learned that parquet is darker than the
storey's other floors; seed 6's pale parquet (201/166/123), brighter than them, was read as floor tiles and
polished concrete though its planks show."""
FLOOR_PER_CLASS = 1500
"""Floor cells per finish and project: a storey's floor holds far more cells than a wall, few rooms each."""


def floor_cells(source: Path, *, params: FinishParams | None = None, per_class: int = FLOOR_PER_CLASS,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, F) descriptors and (n,) floor finish indices (0-based) of a building's labelled floor cells.

    `source` is the building's project, or its labelled floor images as `write_floor_images` keeps them (imaging
    a storey's floor takes minutes, describing its cells seconds: a descriptor is tried on kept images).
    """
    params = params or FinishParams()
    labelled = read_floor_images(source) if source.suffix == ".npz" else labelled_floor_images(source)
    augmenter = np.random.default_rng([seed, 2])
    features, labels = [], []
    for image, classes in labelled:
        found, known = floor_image_cells(image, classes, params, augmenter)
        features += found
        labels += known
    return _balanced(features, labels, len(FLOOR_FINISHES), per_class, seed)


def labelled_floor_images(folder: Path) -> list[tuple[FloorImage, np.ndarray]]:
    """Each storey's floor image of a building project and its (H, W) uint8 true floor finish per pixel (k for
    FLOOR_FINISHES[k − 1], 0 none)."""
    project, wall_set, truth = _labelled_project(folder)
    store = project_store(project)
    gains = wall_gains(cache_folder(project), wall_set, store)
    images, _ = floor_images(StoreBoxes(store.folder), wall_set, project.record.ortho, gains=gains)
    labelled = []
    for image in images:
        origin = image.floor.frame.origin + project.offset
        rooms = storey_rooms(truth, origin[2], image_extent(origin, image.valid.shape, image.pixel_size_m))
        classes = truth_floor_image(origin, image.valid.shape, image.pixel_size_m, rooms)
        labelled.append((image, classes))
    return labelled


def write_floor_images(path: Path, labelled: list[tuple[FloorImage, np.ndarray]]) -> None:
    """`labelled_floor_images` kept in one file, which `floor_cells` reads as it would the project."""
    from pipeline import atomic

    arrays: dict[str, Any] = {"n": np.array(len(labelled))}  # Any: savez_compressed also takes allow_pickle
    for k, (image, classes) in enumerate(labelled):
        arrays |= {f"rgb{k}": image.rgb, f"depth{k}": image.depth_mm, f"count{k}": image.count,
                   f"valid{k}": image.valid, f"truth{k}": classes, f"storey{k}": np.array(image.floor.storey),
                   f"meta{k}": np.array([*image.floor.bounds, image.floor.floor_z, image.pixel_size_m])}
    with atomic.atomic_path(path) as temporary, open(temporary, "wb") as stream:
        np.savez_compressed(stream, **arrays)


def read_floor_images(path: Path) -> list[tuple[FloorImage, np.ndarray]]:
    """The labelled floor images of `write_floor_images`."""
    with np.load(path, allow_pickle=False) as data:
        labelled = []
        for k in range(int(data["n"])):
            meta = data[f"meta{k}"]
            floor = StoreyFloor(str(data[f"storey{k}"]), float(meta[4]), (float(meta[0]), float(meta[1]),
                                                                             float(meta[2]), float(meta[3])))
            image = FloorImage(floor, data[f"rgb{k}"], data[f"depth{k}"], data[f"count{k}"], data[f"valid{k}"],
                               float(meta[5]))
            labelled.append((image, data[f"truth{k}"]))
    return labelled


def floor_image_cells(image: FloorImage, classes: np.ndarray, params: FinishParams, rng: np.random.Generator
                      ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The clean cells of one storey's floor image as scanned and in `AUGMENTED_COPIES` augmented copies (a dimmer
    room's noise, other light, tint, hue, tone and plank direction): descriptors and floor finish indices
    (0-based) per copy."""
    covered = np.zeros(image.valid.shape, bool)
    features, labels = [], []
    for k in range(AUGMENTED_COPIES + 1):
        shown = image if k == 0 else noisier(image, rng)
        surface = surface_pixels(shown.valid, shown.valid, shown.depth_mm)
        found, known = pure_cells(shown.rgb, surface, shown.depth_mm, classes, covered, params, floor_cell_features)
        features.append(found if k == 0 else augment(found, rng, FLOOR_NAMES, FLOOR_CHROMA_SHIFT,
                                                            any_hue=FLOOR_ANY_HUE, any_tone=True, any_direction=True))
        labels.append(known)
    return features, labels


def labelled_cells(image: WallImage, classes: np.ndarray, covered: np.ndarray, params: FinishParams
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The descriptors and finish indices (0-based) of the cells of one wall that make clean samples.

    Args:
        image: the wall's orthoimage.
        classes: (H, W) uint8 true finish per pixel (k for FINISHES[k − 1], 0 unknown).
        covered: (H, W) bool where something hangs on the wall.
        params: the cell size and the fewest surface pixels a cell must show.
    """
    surface = surface_pixels(image.valid, image.visible, image.depth_mm)
    return pure_cells(image.rgb, surface, image.depth_mm, classes, covered, params)


def pure_cells(rgb: np.ndarray, surface: np.ndarray, depth_mm: np.ndarray, classes: np.ndarray, covered: np.ndarray,
               params: FinishParams, describe: Describe = cell_features) -> tuple[np.ndarray, np.ndarray]:
    """`labelled_cells` of any orthoimage: its colour, surface pixels seen and depth, true classes per pixel, with
    the descriptors of `describe`."""
    cell = params.cell_px
    found, count = describe(rgb, surface, depth_mm, cell_px=cell)
    h, w = grid_shape(surface.shape, cell)

    def block(x: np.ndarray) -> np.ndarray:
        return x[: h * cell, : w * cell].reshape(h, cell, w, cell)

    low, high = block(classes).min(axis=(1, 3)), block(classes).max(axis=(1, 3))
    # one finish over the widest context window too: a plaster cell beside a wood dado sees wood in its
    # context, and taught as plaster it would teach that plaster may look textured
    reach = np.ones((max(CONTEXT_CELLS), max(CONTEXT_CELLS)), np.uint8)
    pure = (cv2.erode(low, reach) == cv2.dilate(high, reach)) & (low > 0)
    usable = pure & ~block(covered).any(axis=(1, 3)) & (count >= params.min_seen_px)
    return found[usable], low[usable].astype(np.int64) - 1


def write_training(path: Path, features: np.ndarray, labels: np.ndarray, palette: tuple[str, ...] = FINISHES,
                   names: tuple[str, ...] = NAMES) -> None:
    """The training file `pipeline.finishes.model` reads (descriptors as float16: ample for trees)."""
    from pipeline import atomic

    with atomic.atomic_path(path) as temporary, open(temporary, "wb") as stream:
        np.savez_compressed(stream, features=features.astype(np.float16), labels=labels.astype(np.uint8),
                            names=np.array(names), classes=np.array(palette))


def main(argv: list[str]) -> int:
    if argv[:1] == ["--floor-images"] and len(argv) == 3:
        write_floor_images(Path(argv[1]), labelled_floor_images(Path(argv[2])))
        print(f"{argv[1]}: the floor images of {argv[2]}")
        return 0
    floors = bool(argv) and argv[0] == "--floors"
    argv = argv[1:] if floors else argv
    if len(argv) < 2:
        print(__doc__)
        return 2
    out, folders = Path(argv[0]), [Path(a) for a in argv[1:]]
    cells = floor_cells if floors else project_cells
    palette = FLOOR_FINISHES if floors else FINISHES
    parts = [cells(folder, seed=k) for k, folder in enumerate(folders)]
    features = np.concatenate([p[0] for p in parts])
    labels = np.concatenate([p[1] for p in parts])
    write_training(out, features, labels, palette, FLOOR_NAMES if floors else NAMES)
    counts = ", ".join(f"{name} {int((labels == k).sum())}" for k, name in enumerate(palette))
    print(f"{out}: {len(labels)} cells ({counts})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
