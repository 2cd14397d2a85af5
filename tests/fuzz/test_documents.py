"""Fuzz: seeded corruptions of IFC designs, project, library, truth and detections files are refused in one
line naming the file, or read right.

The cases (`documents.py`) run in one fresh process (`python -m tests.fuzz.documents`), each read in a forked
child of it (`mutate.run_isolated`), as the scan fuzz does: a native crash shows as that case's failure, and the
child's peak memory growth (and its contained IfcOpenShell's) is checked against twice the files' size plus
200 MB. A few cases go through the real CLI and expect exit 2 with one `asis: ...` line on stderr.

The real IFC file is read from ../shared/data in place; its mutations are written to a temporary folder.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import pytest

from pipeline.library import DEFAULT_LIBRARY
from tests.fuzz import documents, mutate
from tests.fuzz.mutate import Mutator

with tempfile.TemporaryDirectory() as _folder:  # the cases keep the base files' bytes, not the files
    CASES = list(documents.cases(Path(_folder)))

KNOWN_GAPS: dict[str, str] = {}
"""Case id → why it cannot pass yet (an xfail that must fail: fixing it removes the entry)."""

ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def verdicts() -> dict[str, dict]:
    """Every case's verdict, judged in one fresh process."""
    return mutate.family_verdicts("tests.fuzz.documents")


@pytest.mark.parametrize("case", mutate.case_params(CASES, KNOWN_GAPS))
def test_mutated_document_is_refused_cleanly_or_read_right(case: documents.DocumentCase,
                                                           verdicts: dict[str, dict]) -> None:
    verdict = verdicts[case.id]
    assert verdict["outcome"] in ("refused", "read"), verdict["detail"]


def test_the_suite_covers_every_family_and_class() -> None:
    families = {case.format for case in CASES}
    assert families >= {"ifc", "project", "truth", "detections", "library"}
    if documents.REAL_IFC.is_file():
        assert "ifcreal" in families
    assert len(CASES) >= 170
    assert len({case.id for case in CASES}) == len(CASES)


def test_every_family_has_refusals_and_reads(verdicts: dict[str, dict]) -> None:
    """The suite exercises both answers: one where everything is refused could hide a reader that refuses
    valid files."""
    outcomes = Counter((row["format"], row["outcome"]) for row in verdicts.values())
    for family in {case.format for case in CASES}:
        assert outcomes[family, "refused"] > 0 and outcomes[family, "read"] > 0, (family, dict(outcomes))


# ---------------------------------------------------------------- through the real command line

CLI_CASES = ["check-self-placement", "check-truncated-stp", "info-garbage-project", "info-pixel-zero",
             "evaluate-truth-nan", "library-show-20000px", "library-show-truncated-png", "library-add-image-../x"]


def _json(document: dict, lie: Mutator | None = None) -> bytes:
    data = json.dumps(document).encode()
    return data if lie is None else mutate.mutate(data, lie, 0)


def _small_ifc(folder: Path) -> bytes:
    """The valid small design of the fuzz cases."""
    return next(c for c in CASES if c.id == "ifc-valid-0").make(folder).read_bytes()


@pytest.mark.parametrize("name", CLI_CASES)
def test_cli_refuses_with_exit_2_and_one_line(name: str, tmp_path: Path) -> None:
    detections = tmp_path / "detections.json"
    detections.write_bytes(_json(documents.detections_document()))
    if name.startswith("check"):
        small_ifc = _small_ifc(tmp_path)
        if name == "check-self-placement":
            design = tmp_path / "design.ifc"
            design.write_bytes(mutate.mutate(small_ifc, documents.IFC_EDITS["self-placement"], 0))
        else:
            design = tmp_path / "design.stp"
            design.write_bytes(small_ifc[: len(small_ifc) // 2])
        arguments = ["check", "--detections", str(detections), "--design", str(design),
                     "--out", str(tmp_path / "report.json")]
        named = design.name
    elif name.startswith("info"):
        project = tmp_path / "project"
        project.mkdir()
        data = (mutate.mutate(b"", mutate.garbage(512), 0) if "garbage" in name else
                _json(documents.project_document(), mutate.json_field(("ortho",), {"pixel_size_m": 0})))
        (project / "project.json").write_bytes(data)
        arguments, named = ["info", str(project)], "project.json"
    elif name == "evaluate-truth-nan":
        truth = tmp_path / "truth.json"
        nan_centre = mutate.json_field(("objects", 0, "center", 1), documents.NAN)
        truth.write_bytes(_json(documents.truth_document(), nan_centre))
        arguments, named = ["evaluate", str(detections), "--truth", str(truth)], "truth.json"
    elif name == "library-add-image-../x":
        arguments = ["library", "add-image", "../x", str(DEFAULT_LIBRARY / documents.PNG), "--size-mm",
                     "100", "100", "--library", str(tmp_path / "library")]
        named = "../x"
    else:
        library = tmp_path / "library"
        shutil.copytree(DEFAULT_LIBRARY, library)
        png = library / documents.PNG
        png.write_bytes(documents.png_declaring(20000, 20000) if "20000" in name else png.read_bytes()[:600])
        arguments, named = ["library", "show", str(library)], documents.PNG
    done = subprocess.run([sys.executable, "-m", "app.cli", *arguments], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, check=False)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("asis: ") and named in lines[0], lines
    assert not (tmp_path / "report.json").exists() and not (tmp_path / "x_colour.png").exists()
