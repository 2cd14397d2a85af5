"""The learned classifier of issue 12: a small neural network over the library's types plus "not an object".

It sees `descriptor.describe` of a place (relief, colour and local-feature parts) and is trained with
scikit-learn's `MLPClassifier`, first on renderings of the library's own templates (`augment`), so it works
before any review, then also on the places reviewers decided (`learn`). It is kept as numbers only, in an
`.npz` without pickles: the network's weights (a forward pass is three lines of numpy), and the training
set it was fitted on, so that learning from reviews refits from the same places in seconds without
rendering them again. The file names the library's content hash; a file that is unreadable, of another
format or of another library is rebuilt (or ignored) with a warning, never trusted.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPClassifier
from threadpoolctl import threadpool_limits

from pipeline import atomic
from pipeline.classify.augment import NOT_AN_OBJECT, training_places
from pipeline.classify.descriptor import SIZE
from pipeline.library import Library, Template

FORMAT = 3
"""Bumped whenever the descriptor, the augmentations or the network change: older files are rebuilt."""
RENDERINGS_PER_TYPE = 150
_HIDDEN = 48
_REVIEW_WEIGHT = 4
"""Weight of each reviewed place's descriptors (5 shifts each, so 20 renderings' worth per decision) in the fit:
a reviewer's word outweighs a rendering."""


@dataclass(frozen=True)
class Classifier:
    """A fitted network and the training set it came from."""

    classes: tuple[str, ...]
    """Library type names, then `NOT_AN_OBJECT`."""
    mean: np.ndarray
    scale: np.ndarray
    """(SIZE,) standardisation of descriptors."""
    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    library_key: str
    """`library_key` of the library it was trained for."""
    train_x: np.ndarray
    """(n, SIZE) float32 descriptors of the places it was fitted on."""
    train_y: np.ndarray
    """(n,) int16 class indices of those places."""
    reviewed: int = 0
    """How many reviewed detections it also learned from (0: trained from the library alone)."""
    level_offsets_mm: tuple[tuple[str, float], ...] = ()
    """(type, mm): how far the reviewed products of a type stand above their drawing, median over the reviews
    (a catalogue's depth is often a nominal figure); the relief cues compare against the drawing so raised."""

    def probabilities(self, descriptors: np.ndarray) -> np.ndarray:
        """(n, len(classes)) class probabilities of (n, SIZE) descriptors."""
        hidden = (np.asarray(descriptors, np.float64) - self.mean) / self.scale
        for weight, bias in zip(self.weights[:-1], self.biases[:-1]):
            hidden = np.maximum(hidden @ weight + bias, 0.0)
        logits = hidden @ self.weights[-1] + self.biases[-1]
        logits -= logits.max(axis=1, keepdims=True)
        odds = np.exp(logits)
        return odds / odds.sum(axis=1, keepdims=True)

    def save(self, path: Path) -> None:
        """Write atomically (a reader never sees half a file): numbers only, loadable without pickles."""
        header = {"format": FORMAT, "classes": list(self.classes), "library_key": self.library_key,
                  "layers": len(self.weights), "reviewed": self.reviewed,
                  "level_offsets_mm": [list(pair) for pair in self.level_offsets_mm]}
        arrays: dict[str, Any] = {"header": np.array(json.dumps(header)), "mean": self.mean, "scale": self.scale,
                                  "train_x": self.train_x, "train_y": self.train_y}
        arrays |= {f"weight{k}": w for k, w in enumerate(self.weights)}
        arrays |= {f"bias{k}": b for k, b in enumerate(self.biases)}
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".npz")
        try:
            with os.fdopen(handle, "wb") as temporary:
                np.savez_compressed(temporary, **arrays)
            os.replace(name, path)
        except BaseException:
            Path(name).unlink(missing_ok=True)
            raise


class ClassifierFileError(Exception):
    """A classifier file that cannot be used; the message says why (it is then rebuilt or ignored)."""


def load_classifier(path: Path, library_key: str) -> Classifier:
    """The classifier stored at `path`, if it is whole, of today's format and made for `library_key`."""
    try:
        with np.load(path, allow_pickle=False) as stored:
            header = json.loads(str(stored["header"]))
            if header.get("format") != FORMAT:
                raise ClassifierFileError(f"format {header.get('format')}, not {FORMAT}")
            if header.get("library_key") != library_key:
                raise ClassifierFileError("made for another library")
            layers = int(header["layers"])
            classifier = Classifier(tuple(header["classes"]), stored["mean"], stored["scale"],
                                    tuple(stored[f"weight{k}"] for k in range(layers)),
                                    tuple(stored[f"bias{k}"] for k in range(layers)), library_key,
                                    stored["train_x"], stored["train_y"], int(header["reviewed"]),
                                    tuple((str(k), float(v)) for k, v in header["level_offsets_mm"]))
    except ClassifierFileError:
        raise
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as error:
        raise ClassifierFileError(f"unreadable ({type(error).__name__}: {error})") from None
    _check_shapes(classifier)
    return classifier


def _check_shapes(classifier: Classifier) -> None:
    widths = [SIZE] + [w.shape[1] for w in classifier.weights]
    if (classifier.mean.shape != (SIZE,) or classifier.scale.shape != (SIZE,) or widths[-1] != len(classifier.classes)
            or any(w.shape != (a, b) for w, a, b in zip(classifier.weights, widths[:-1], widths[1:]))
            or any(b.shape != (w.shape[1],) for w, b in zip(classifier.weights, classifier.biases))
            or classifier.train_x.ndim != 2 or classifier.train_x.shape[1] != SIZE
            or classifier.train_y.shape != (len(classifier.train_x),)
            or not all(np.isfinite(w).all() for w in classifier.weights + classifier.biases)):
        raise ClassifierFileError("its arrays do not fit together")


def library_key(library: Library, pixel_size_m: float) -> str:
    """Hash of what the classifier is trained from: the library's entries and template contents, the pixel
    size (to 0.1 mm: a wall's pixel is its height over its rows, a hair off the nominal size), and `FORMAT`.
    A library edited in place (an image replaced) gets another key. Free-standing objects are not trained on,
    so they are left out (a library's key is the same with or without them)."""
    pixel_size_m = nominal_pixel(pixel_size_m)
    wall_entries = [e.model_dump(mode="json") for e in library.entries if not e.free_standing]
    digest = hashlib.sha256(json.dumps({"format": FORMAT, "pixel_size_m": pixel_size_m,
                                        "entries": wall_entries},
                                       sort_keys=True).encode())
    for template in library.templates(pixel_size_m):
        digest.update(np.ascontiguousarray(template.depth_mm, np.float32).tobytes())
        if template.colour is not None:
            digest.update(np.ascontiguousarray(template.colour).tobytes())
    return digest.hexdigest()[:20]


def nominal_pixel(pixel_size_m: float) -> float:
    """A pixel size to 0.1 mm: the one classifier serves walls whose pixels differ by rounding."""
    return round(pixel_size_m, 4)


def default_cache_folder() -> Path:
    """Where library-trained classifiers are kept: `$ASIS_CACHE_DIR`, else `~/.cache/asis`, under `classifiers`."""
    root = os.environ.get("ASIS_CACHE_DIR") or Path.home() / ".cache" / "asis"
    return Path(root) / "classifiers"


def library_classifier(library: Library, pixel_size_m: float, *, cache: Path | None = None
                       ) -> tuple[Classifier, list[str]]:
    """The classifier trained from `library` alone: read from the cache when it is there and sound, else
    trained (seconds) and stored. Returns it and the warnings (a cache file that was rebuilt, and why)."""
    pixel_size_m = nominal_pixel(pixel_size_m)
    key = library_key(library, pixel_size_m)
    path = (cache or default_cache_folder()) / f"{key}.npz"
    notes: list[str] = []
    if path.is_file():
        try:
            return load_classifier(path, key), notes
        except ClassifierFileError as problem:
            notes.append(f"classifier cache {path}: {problem}; rebuilt from the library")
    classifier = train_from_library(library.templates(pixel_size_m), key, pixel_size_m=pixel_size_m)
    try:
        classifier.save(path)
    except OSError as error:
        notes.append(f"classifier cache {path}: not written ({atomic.os_cause(error)}); trained again next time")
    return classifier, notes


def train_from_library(templates: list[Template], key: str, *, pixel_size_m: float,
                       per_type: int = RENDERINGS_PER_TYPE) -> Classifier:
    """A classifier fitted on renderings of `templates` alone."""
    x, labels = training_places(templates, per_type=per_type, pixel_size_m=pixel_size_m)
    classes = tuple(t.name for t in templates) + (NOT_AN_OBJECT,)
    y = np.array([classes.index(label) for label in labels], np.int16)
    return fit(x, y, classes, key)


def fit(x: np.ndarray, y: np.ndarray, classes: tuple[str, ...], key: str, *, reviewed_x: np.ndarray | None = None,
        reviewed_y: np.ndarray | None = None, reviewed: int = 0) -> Classifier:
    """Fit the network on renderings (x, y), plus reviewed places weighted `_REVIEW_WEIGHT` times each.

    The classifier keeps (x, y) as its training set, not the reviewed places: learning again starts from the
    renderings, so a review is never counted twice. `reviewed` is how many reviewed detections gave those places.
    """
    fit_x, fit_y, weight = x, y, np.ones(len(x))
    if reviewed_x is not None and reviewed_y is not None and len(reviewed_x):
        # A weight, not copies: the same loss (scikit-learn averages over the weights' sum) on fewer rows.
        fit_x = np.concatenate([x, reviewed_x])
        fit_y = np.concatenate([y, reviewed_y])
        weight = np.concatenate([weight, np.full(len(reviewed_x), float(_REVIEW_WEIGHT))])
    mean = np.average(fit_x, axis=0, weights=weight)
    scale = np.sqrt(np.average((fit_x - mean) ** 2, axis=0, weights=weight))
    scale = np.where(scale > 1e-6, scale, 1.0)
    # A strong weight penalty: renderings are not scans, and an overconfident network would outvote the cues.
    network = MLPClassifier(hidden_layer_sizes=(_HIDDEN,), alpha=1.0, solver="lbfgs", max_iter=200, random_state=0)
    # One BLAS thread: on a few thousand places, threads fighting over shared cores cost 20× (1 s → 20 s).
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore", ConvergenceWarning)  # 200 iterations suffice; more overfit renderings
        network.fit(((fit_x - mean) / scale).astype(np.float32), fit_y, sample_weight=weight)
    weights, biases = _all_classes(network, len(classes))
    return Classifier(classes, mean, scale, weights, biases, key, x.astype(np.float32), y.astype(np.int16), reviewed)


def _all_classes(network: MLPClassifier, count: int) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """The network's layers with an output for every class, in class order (a class absent from the training
    set gets a very low logit): scikit-learn sizes its output by the classes it saw."""
    weights = [np.asarray(w, np.float64) for w in network.coefs_]
    biases = [np.asarray(b, np.float64) for b in network.intercepts_]
    seen = np.asarray(network.classes_, int)
    if len(seen) == 2:  # a binary network has one logistic output: as two softmax logits, 0 and z
        weights[-1] = np.concatenate([np.zeros_like(weights[-1]), weights[-1]], axis=1)
        biases[-1] = np.concatenate([np.zeros_like(biases[-1]), biases[-1]])
    last_w = np.zeros((weights[-1].shape[0], count))
    last_b = np.full(count, -30.0)
    last_w[:, seen] = weights[-1]
    last_b[seen] = biases[-1]
    return tuple(weights[:-1]) + (last_w,), tuple(biases[:-1]) + (last_b,)


LEARNED_FILE = "classifier.npz"
"""A project's classifier learned from its reviews, in the project folder."""


def project_classifier(project_folder: Path, library: Library, pixel_size_m: float, *, cache: Path | None = None
                       ) -> tuple[Classifier, list[str]]:
    """The classifier a project detects with: the one learned from its reviews when it was made for this
    library (and is sound), else the library's. Returns it and the warnings (a learned file ignored, and why)."""
    path = project_folder / LEARNED_FILE
    notes: list[str] = []
    if path.is_file():
        try:
            return load_classifier(path, library_key(library, pixel_size_m)), notes
        except ClassifierFileError as problem:
            notes.append(f"{path}: {problem}; detecting with the library-trained classifier "
                            "(`asis learn` learns from the reviews again)")
    classifier, more = library_classifier(library, pixel_size_m, cache=cache)
    return classifier, notes + more
