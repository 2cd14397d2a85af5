"""Fixtures of the app tests: each module that edits a project works on its own copy of the example, never on
the session-wide `small_example` (which other modules, e.g. tests/pipeline/test_run.py, read as built)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.project import Project, open_project


def copy_project(project: Project, folder: Path) -> Project:
    """A copy of `project` in `folder` (modification times kept, so its caches stay valid)."""
    shutil.copytree(project.folder, folder, symlinks=True)
    return open_project(folder)


@pytest.fixture(scope="module")
def example_copy(small_example, tmp_path_factory: pytest.TempPathFactory) -> Project:
    """This module's own copy of the example project, free to edit."""
    return copy_project(small_example, tmp_path_factory.mktemp("example-copy") / "corridor")
