"""Fixtures of the app tests: each module that edits a project works on its own copy of the example, never on
the session-wide `small_example` (which other modules, e.g. tests/pipeline/test_run.py, read as built)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.io.ply import write_ply
from pipeline.models import Alternative, Detection
from pipeline.project import Project, create_project, open_project


def tiny_project(folder: Path, *, scan: str = "a.ply", points: int = 100) -> Project:
    """A project at `folder / "project"` of one random coloured scan `folder / scan` (seed 0), for tests that
    need a real project but no walls."""
    rng = np.random.default_rng(0)
    folder.mkdir(parents=True, exist_ok=True)
    write_ply(folder / scan, rng.uniform(0, 2, (points, 3)).astype(np.float32),
              rng.integers(0, 255, (points, 3)).astype(np.uint8))
    return create_project(folder / "project", [folder / scan])[0]


def copy_project(project: Project, folder: Path) -> Project:
    """A copy of `project` in `folder` (modification times kept, so its caches stay valid)."""
    shutil.copytree(project.folder, folder, symlinks=True)
    return open_project(folder)


@pytest.fixture(scope="module")
def example_copy(small_example, tmp_path_factory: pytest.TempPathFactory) -> Project:
    """This module's own copy of the example project, free to edit."""
    return copy_project(small_example, tmp_path_factory.mktemp("example-copy") / "corridor")


def detection(id_: str, wall: str, status: str = "proposed", score: float = 0.9,
               alternatives: tuple[tuple[str, float], ...] = ()) -> Detection:
    """A detection on `wall` of the given review status, score and runner-up types."""
    return Detection(id=id_, type="socket", wall=wall, center=(1.0, 0.0, 1.0), u=1.0, v=1.0, width=0.08,
                     height=0.08, score=score, alpha=1.0, source="depth", status=status,  # type: ignore[arg-type]
                     alternatives=[Alternative(type=t, score=s) for t, s in alternatives])
