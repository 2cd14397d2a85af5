"""Training cells for the finish classifier, from labelled regions of example buildings.

    python -m pipeline.finishes.train OUT.npz PROJECT [PROJECT ...]

Each PROJECT is a generated building (`asis example --building`) of a *training* seed whose walls are cached
(`asis walls`); its `walls_truth.json` gives every face's finish regions. A cell is a sample when its 4 × 4
pixels all lie in one true finish, nothing hangs on them, and enough of its surface was seen. At most
`PER_CLASS` cells per finish and project are kept, drawn at random (a fixed seed), so rare finishes (glass)
weigh as much as common ones (plaster).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pipeline.evaluate_finishes import paired_faces, truth_finish_image
from pipeline.finishes.classes import FINISHES
from pipeline.finishes.features import NAMES, cell_features, grid_shape, surface_pixels
from pipeline.models import BuildingTruth, FinishParams
from pipeline.project import open_project
from pipeline.wallcache import cached_wall_set

PER_CLASS = 2500


def project_cells(folder: Path, *, params: FinishParams | None = None, per_class: int = PER_CLASS,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, F) descriptors and (n,) finish indices (0-based) of a building project's labelled cells."""
    params = params or FinishParams()
    project = open_project(folder)
    wall_set = cached_wall_set(project)
    if wall_set is None:
        raise SystemExit(f"{folder}: walls are not cached; run `asis walls {folder}` first")
    truth = BuildingTruth.model_validate_json((folder / "walls_truth.json").read_text())
    records = [image.record.contract() for image in wall_set.images]
    pairs = paired_faces(records, truth.faces)
    pixel = project.record.ortho.pixel_size_m
    cell = params.cell_px
    features, labels = [], []
    for image, record in zip(wall_set.images, records):
        face = pairs.get(record["id"])
        if face is None or not face.finishes:
            continue
        surface = surface_pixels(image.valid, image.visible, image.depth_mm)
        found, count = cell_features(image.rgb, surface, image.depth_mm, cell_px=cell)
        classes, covered = truth_finish_image(record, face, surface.shape, pixel)
        h, w = grid_shape(surface.shape, cell)

        def block(x: np.ndarray) -> np.ndarray:
            return x[: h * cell, : w * cell].reshape(h, cell, w, cell)

        low, high = block(classes).min(axis=(1, 3)), block(classes).max(axis=(1, 3))
        usable = (low == high) & (low > 0) & ~block(covered).any(axis=(1, 3)) & (count >= params.min_seen_px)
        features.append(found[usable])
        labels.append(low[usable].astype(np.int64) - 1)
    if not features:
        return np.zeros((0, len(NAMES)), np.float32), np.zeros(0, np.int64)
    all_features, all_labels = np.concatenate(features), np.concatenate(labels)
    rng = np.random.default_rng(seed)
    keep = []
    for k in range(len(FINISHES)):
        rows = np.flatnonzero(all_labels == k)
        keep.append(rng.choice(rows, min(per_class, len(rows)), replace=False) if len(rows) else rows)
    chosen = np.sort(np.concatenate(keep))
    return all_features[chosen], all_labels[chosen]


def write_training(path: Path, features: np.ndarray, labels: np.ndarray) -> None:
    """The training file `pipeline.finishes.model` reads (descriptors as float16: ample for trees)."""
    from pipeline import atomic

    with atomic.atomic_path(path) as temporary, open(temporary, "wb") as stream:
        np.savez_compressed(stream, features=features.astype(np.float16), labels=labels.astype(np.uint8),
                            names=np.array(NAMES), classes=np.array(FINISHES))


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    out, folders = Path(argv[0]), [Path(a) for a in argv[1:]]
    parts = [project_cells(folder, seed=k) for k, folder in enumerate(folders)]
    features = np.concatenate([p[0] for p in parts])
    labels = np.concatenate([p[1] for p in parts])
    write_training(out, features, labels)
    counts = ", ".join(f"{name} {int((labels == k).sum())}" for k, name in enumerate(FINISHES))
    print(f"{out}: {len(labels)} cells ({counts})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
