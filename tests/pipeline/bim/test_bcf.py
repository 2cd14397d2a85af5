"""BCF from a check: one topic per issue, element selected, snapshot inside, valid against the official XSDs."""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import pytest

from pipeline.bim.bcf import check_issues, write_bcf
from pipeline.bim.check import CheckResult
from pipeline.bim.ifc import stable_guid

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
OBJECTS = {
    "matched": [{"detection": "d-u1", "type": "unknown", "center": [0.5, -0.02, 1.5], "size_mm": [300, 40, 200],
                 "global_id": "0uA7tM3fX1Jv9yq2mH0cLp", "ifc_class": "IfcBuildingElementProxy"}],
    "size_mismatched": [{"detection": "d-c1", "type": "cabinet", "center": [3.0, -0.3, 0.45],
                         "size_mm": [800, 450, 980], "global_id": "1Qe9bK2sW3Xr5tY7uI9oPa",
                         "ifc_class": "IfcFurniture", "name": "cabinet", "design_size_mm": [800, 450, 900],
                         "size_difference_mm": [0.0, 0.0, 80.0]}],
    "missing_from_design": [{"detection": "d-u2", "type": "unknown", "center": [1.5, -0.02, 1.2],
                             "size_mm": [120, 40, 80]}],
    "not_found_in_scan": [{"global_id": "2Zx8cV4bN6mM1aS3dF5gHj", "ifc_class": "IfcFurniture", "name": "desk",
                           "center": [2.0, -0.4, 0.375], "size_mm": [1200, 600, 750]}],
}
WITH_OBJECTS = dataclasses.replace(RESULT, objects=OBJECTS, extra=[
    *RESULT.extra, {"detection": "d-u1", "type": "unknown", "center": [0.5, 0, 1.5]},
    {"detection": "d-u2", "type": "unknown", "center": [1.5, 0, 1.2]},
    {"detection": "d-c1", "type": "cabinet", "center": [3.0, -0.3, 0.45]}])
_SCHEMAS = {".bcf": "markup.xsd", ".bcfv": "visinfo.xsd", ".version": "version.xsd", ".bcfp": "project.xsd"}


def _valid_topics(path: Path, shared_data: Path, version: str) -> tuple[bytes, bytes]:
    """The archive's markups (titles, descriptions) and viewpoints (selected GUIDs), each file checked against
    the official schema of its kind and a snapshot per topic."""
    import xmlschema

    schemas = {suffix: xmlschema.XMLSchema(str(shared_data / "bcf" / f"v{version}" / name))
               for suffix, name in _SCHEMAS.items()}
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        markups = [n for n in names if n.endswith("markup.bcf")]
        assert len([n for n in names if n.endswith(".png")]) == len(markups), "a snapshot per topic"
        for name in names:
            suffix = Path(name).suffix
            if suffix in schemas:
                errors = list(schemas[suffix].iter_errors(archive.read(name).decode("utf-8")))
                assert errors == [], (name, errors[:1])
        return (b"".join(archive.read(n) for n in markups),
                b"".join(archive.read(n) for n in names if n.endswith(".bcfv")))


@pytest.mark.parametrize("version", ["2.1", "3.0"])
def test_topics_validate_against_the_official_schemas(shared_data: Path, tmp_path: Path, version: str) -> None:
    path = tmp_path / "issues.bcf"
    issues = check_issues(RESULT, {"2an1kuodPHBxc2u5DGD8Sn": [3, 0, 1.05]}, "p")
    assert write_bcf(path, issues, WALLS, version=version) == 3
    titles, selected = _valid_topics(path, shared_data, version)
    assert titles.count(b"<Title>") == 3
    assert b"3YudtZib1UfPHqoSThVk_v" in selected and b"2an1kuodPHBxc2u5DGD8Sn" in selected
    assert b"Missing: extinguisher" in titles and b"Not in the design: socket_1gang" in titles


@pytest.mark.parametrize("version", ["2.1", "3.0"])
def test_each_deviation_by_size_is_a_topic_at_its_object(shared_data: Path, tmp_path: Path, version: str) -> None:
    issues = check_issues(WITH_OBJECTS, {"2an1kuodPHBxc2u5DGD8Sn": [3, 0, 1.05]}, "p")
    by_title = {issue.title: issue for issue in issues}
    assert sorted(by_title) == ["Displaced: switch_1gang", "Missing: extinguisher", "Not found in the scan: desk",
                                "Not in the design: socket_1gang", "Not in the design: unknown",
                                "Size differs from the design: cabinet"], \
        "the matched unknown is no issue; the by-size rows replace the compared detections' extra topics"
    assert by_title["Not found in the scan: desk"].centre.tolist() == [2.0, -0.4, 0.375]
    assert by_title["Not in the design: unknown"].guid == stable_guid("p", "element", "d-u2")
    assert "differs by +0, +0, +80 mm" in by_title["Size differs from the design: cabinet"].description
    path = tmp_path / "issues.bcf"
    assert write_bcf(path, issues, WALLS, version=version) == 6
    titles, selected = _valid_topics(path, shared_data, version)
    assert titles.count(b"<Title>") == 6
    for guid in ("1Qe9bK2sW3Xr5tY7uI9oPa", "2Zx8cV4bN6mM1aS3dF5gHj", stable_guid("p", "element", "d-u2")):
        assert guid.encode() in selected
    assert b"0uA7tM3fX1Jv9yq2mH0cLp" not in selected, "a matched object raises no topic"
