"""Fuzz: seeded mutations of every scan format are refused in one line naming the file, or read exactly.

The cases run in one fresh process (`python -m tests.fuzz.scans`), each read in a forked child of it
(`mutate.run_isolated`): a native crash shows as that case's failure instead of ending the run, the child's peak
memory growth (and its contained reader's) is checked against twice the file's size plus 200 MB, and the forking
parent is clean and single-threaded whatever this session has started. A handful of cases also go through the
real CLI: exit 2 and exactly one `asis: ` line on stderr.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from tests.fuzz import mutate, scans

with tempfile.TemporaryDirectory() as _folder:  # the cases keep the base files' bytes, not the files
    CASES = list(scans.cases(Path(_folder)))

KNOWN_GAPS: dict[str, str] = {}
"""Case id → why it cannot pass yet (an xfail that must fail: fixing it removes the entry)."""


ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def verdicts() -> dict[str, dict]:
    """Every case's verdict, judged in one fresh process."""
    return mutate.family_verdicts("tests.fuzz.scans")


@pytest.mark.parametrize("case", mutate.case_params(CASES, KNOWN_GAPS))
def test_mutated_scan_is_refused_cleanly_or_read_exactly(case: scans.ScanCase, verdicts: dict[str, dict]) -> None:
    verdict = verdicts[case.id]
    assert verdict["outcome"] in ("refused", "read"), verdict["detail"]


def test_the_suite_covers_every_format_and_class() -> None:
    formats = {case.format for case in CASES}
    assert formats == {"ply-binary", "ply-ascii", "pcd-ascii", "pcd-binary", "pcd-binary-compressed", "las",
                       "laz", "e57", "xyz", "pts"}
    assert len(CASES) >= 300
    assert len({case.id for case in CASES}) == len(CASES)


CLI_CASES = ["pcd-binary-field-renamed-0", "laz-flip-chunk-offset-1", "las-vlr-count-2^31-0",
             "e57-count-10^12-0", "ply-binary-count-2^63-0", "xyz-non-utf8-name-0"]


@pytest.mark.parametrize("case_id", CLI_CASES)
def test_cli_says_one_line_and_exits_2(case_id: str, tmp_path: Path) -> None:
    case = next(c for c in CASES if c.id == case_id)
    path = case.make(tmp_path)
    if case.must_read:  # a valid file under an odd name: refused here by cutting it, to test the message
        path.write_bytes(path.read_bytes()[:-100])
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "info", os.fsencode(path)], check=False, capture_output=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    lines = done.stderr.decode(errors="replace").splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("asis: "), lines
