"""BCF from a check: one topic per issue, element selected, snapshot inside, valid against the official XSDs."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from pipeline.bim.bcf import check_issues, write_bcf
from pipeline.bim.check import CheckResult

WALLS = [{"id": "W1", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 4,
          "height": 2.7}]
RESULT = CheckResult(
    found=[],
    displaced=[{"global_id": "2an1kuodPHBxc2u5DGD8Sn", "type": "switch_1gang", "detection": "d-1", "d1_mm": 300.0,
                "d2_mm": 0.0}],
    missing=[{"global_id": "3YudtZib1UfPHqoSThVk_v", "type": "extinguisher", "center": [1, 0, 0.7]}],
    extra=[{"detection": "d-9", "type": "socket_1gang", "center": [2, 0, 0.3]}],
    skipped=[],
)
_SCHEMAS = {".bcf": "markup.xsd", ".bcfv": "visinfo.xsd", ".version": "version.xsd", ".bcfp": "project.xsd"}


@pytest.mark.parametrize("version", ["2.1", "3.0"])
def test_topics_validate_against_the_official_schemas(shared_data: Path, tmp_path: Path, version: str) -> None:
    import xmlschema

    path = tmp_path / "issues.bcf"
    issues = check_issues(RESULT, {"2an1kuodPHBxc2u5DGD8Sn": [3, 0, 1.05]}, "p")
    assert write_bcf(path, issues, WALLS, version=version) == 3
    schemas = {suffix: xmlschema.XMLSchema(str(shared_data / "bcf" / f"v{version}" / name))
               for suffix, name in _SCHEMAS.items()}
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        markups = [n for n in names if n.endswith("markup.bcf")]
        assert len(markups) == 3
        assert len([n for n in names if n.endswith(".png")]) == 3, "a snapshot per topic"
        for name in names:
            suffix = Path(name).suffix
            if suffix in schemas:
                errors = list(schemas[suffix].iter_errors(archive.read(name).decode("utf-8")))
                assert errors == [], (name, errors[:1])
        selected = b"".join(archive.read(n) for n in names if n.endswith(".bcfv"))
        assert b"3YudtZib1UfPHqoSThVk_v" in selected and b"2an1kuodPHBxc2u5DGD8Sn" in selected
        titles = b"".join(archive.read(n) for n in markups)
        assert b"Missing: extinguisher" in titles and b"Not in the design: socket_1gang" in titles
