"""Shared fixtures: third-party data read in place from ../shared/data, and small example projects."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session", autouse=True)
def classifier_cache(tmp_path_factory: pytest.TempPathFactory):
    """Library-trained classifiers go to a folder of this test session, not the user's cache: each session
    trains them afresh (seconds per library), and a stale file of an older format is never read."""
    before = os.environ.get("ASIS_CACHE_DIR")
    os.environ["ASIS_CACHE_DIR"] = str(tmp_path_factory.mktemp("asis-cache"))
    yield Path(os.environ["ASIS_CACHE_DIR"])
    if before is None:
        del os.environ["ASIS_CACHE_DIR"]
    else:
        os.environ["ASIS_CACHE_DIR"] = before


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real third-party files; a skip outside our machines, a failure in CI."""
    if not SHARED_DATA.is_dir():
        message = f"third-party test data not found at {SHARED_DATA}"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
    return SHARED_DATA


@pytest.fixture(scope="session")
def small_example(tmp_path_factory: pytest.TempPathFactory):
    """The example building at 0.15° scanner steps (~2.3 M points per station), built once per session."""
    from examples.building import generate_example

    return generate_example(tmp_path_factory.mktemp("example") / "corridor", seed=3, angular_step_deg=0.15)
