"""The finish classifier: scikit-learn's extra-trees (the semantic-mapping seed's randomised trees) over the
cell descriptors of `features.py`.

What is stored is the labelled training cells (`training.npz`, written by `pipeline.finishes.train` from
regions of example buildings of training seeds, never the evaluation seeds), not a pickled forest: a forest
is tens of megabytes and tied to one scikit-learn version, while fitting it again from the cells takes about
a second and gives the same trees for the same `random_state`. A process fits it once, on first use.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.ensemble import ExtraTreesClassifier

from pipeline.errors import AsisError
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES
from pipeline.finishes.features import FLOOR_NAMES, NAMES

TRAINING_FILE = Path(__file__).with_name("training.npz")
FLOOR_TRAINING_FILE = Path(__file__).with_name("floor_training.npz")
"""The floors' cells (`pipeline.finishes.floors`), classes `FLOOR_FINISHES`."""


@dataclass(frozen=True)
class FinishClassifier:
    forest: ExtraTreesClassifier
    classes: tuple[str, ...]
    """Finish names of the forest's probability columns (in `palette` order)."""
    palette: tuple[str, ...] = FINISHES
    """Every finish it may name: `FINISHES` for walls, `FLOOR_FINISHES` for floors."""

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """(..., F) descriptors → (..., K) probability of each finish of the palette."""
        flat = features.reshape(-1, features.shape[-1])
        out = np.zeros((len(flat), len(self.palette)), np.float32)
        if len(flat):
            columns = [self.palette.index(name) for name in self.classes]
            out[:, columns] = self._mean_tree_probabilities(np.ascontiguousarray(flat, np.float32))
        return out.reshape(*features.shape[:-1], len(self.palette))

    def _mean_tree_probabilities(self, flat: np.ndarray) -> np.ndarray:
        """The forest's `predict_proba`, summed over its trees in the same order (so the same numbers) but without
        its per-tree joblib dispatch and warning filters: a third of the prediction time on one wall's cells."""
        total = np.zeros((len(flat), len(self.classes)))
        for tree in self.forest.estimators_:
            total += tree.predict_proba(flat, check_input=False)
        total /= len(self.forest.estimators_)
        return total


MAX_DEPTH = 16
"""Deep enough for these classes; deeper trees only slow prediction (each cell walks one path per tree)."""


def fit_classifier(features: np.ndarray, labels: np.ndarray, *, trees: int = 30, seed: int = 0,
                   palette: tuple[str, ...] = FINISHES) -> FinishClassifier:
    """A forest over (n, F) descriptors and their (n,) finish indices (0-based into `palette`)."""
    forest = ExtraTreesClassifier(n_estimators=trees, max_depth=MAX_DEPTH, min_samples_leaf=2, max_features="sqrt",
                                  n_jobs=1, random_state=seed)
    forest.fit(features, labels)
    return FinishClassifier(forest, tuple(palette[int(k)] for k in forest.classes_), palette)


def read_training(path: Path, palette: tuple[str, ...] = FINISHES, names: tuple[str, ...] = NAMES
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The (n, F) float32 descriptors and (n,) int labels of a training file, checked against this code."""
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = tuple(str(n) for n in data["names"])
            classes = tuple(str(c) for c in data["classes"])
            features, labels = data["features"].astype(np.float32), data["labels"].astype(np.int64)
    except (OSError, KeyError, ValueError) as error:
        raise AsisError(f"{path}: finish training cells unreadable: {error}") from None
    if stored != names or classes != palette:
        raise AsisError(f"{path}: finish training cells were made for other features or finishes; "
                        "run `python -m pipeline.finishes.train` again")
    return features, labels


@functools.cache
def load_classifier(trees: int = 30, path: Path = TRAINING_FILE, palette: tuple[str, ...] = FINISHES,
                    names: tuple[str, ...] = NAMES) -> FinishClassifier:
    """The forest fitted on the stored training cells (once per process, tree count and file)."""
    features, labels = read_training(path, palette, names)
    return fit_classifier(features, labels, trees=trees, palette=palette)


def load_floor_classifier(trees: int = 30) -> FinishClassifier:
    """The floor finishes' forest, fitted on `FLOOR_TRAINING_FILE`."""
    return load_classifier(trees, FLOOR_TRAINING_FILE, FLOOR_FINISHES, FLOOR_NAMES)
