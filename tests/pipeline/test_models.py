"""JSON documents (project, library, truth, detections files) are read in one place: every malformed one is
one line `FILE: field.path: problem`, and parameters are refused outside the range their stage needs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.errors import AsisError, ProjectError
from pipeline.evaluate import TruthFile
from pipeline.models import BuildingTruth, DetectionsFile, OrthoParams, ProjectFile, WallParams, read_json_model
from pipeline.project import open_project
from tests.pipeline.bim.test_ifc import WALLS, _detections

PROJECT = {"name": "p", "offset": [0, 0, 0], "scans": []}


def _detections_document() -> dict:
    return json.loads(DetectionsFile(walls=WALLS, detections=_detections()).model_dump_json())


def _written(tmp_path: Path, document: dict) -> Path:
    path = tmp_path / "detections.json"
    path.write_text(json.dumps(document))
    return path


def _refusal(path: Path) -> str:
    """The one-line message reading the detections file at `path` gives."""
    with pytest.raises(AsisError) as raised:
        read_json_model(path, DetectionsFile, "detections file")
    return str(raised.value)


def _project(tmp_path: Path, document: object) -> Path:
    (tmp_path / "project.json").write_text(json.dumps(document))
    return tmp_path


def test_garbage_bytes_in_a_project_file_are_one_line(tmp_path: Path) -> None:
    (tmp_path / "project.json").write_bytes(b'{"name": "\xff\xfe"}')
    with pytest.raises(ProjectError, match=r"project.json: not a project file: not UTF-8 text \(byte 0xff at "
                                           r"offset 10\)$"):
        open_project(tmp_path)


def test_deeply_nested_json_is_refused_without_recursion(tmp_path: Path) -> None:
    (tmp_path / "project.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ProjectError, match=r"project.json: not valid JSON \(recursion limit exceeded"):
        open_project(tmp_path)


@pytest.mark.parametrize("value, problem", [
    (0, "ortho.pixel_size_m: Input should be greater than or equal to 0.001"),
    (-0.005, "ortho.pixel_size_m: Input should be greater than or equal to 0.001"),
    (1e300, "ortho.pixel_size_m: Input should be less than or equal to 0.1"),
    ("5 mm", "ortho.pixel_size_m: Input should be a valid number, unable to parse string as a number"),
])
def test_pixel_size_outside_its_range_is_refused(tmp_path: Path, value: object, problem: str) -> None:
    _project(tmp_path, PROJECT | {"ortho": {"pixel_size_m": value}})
    with pytest.raises(ProjectError) as raised:
        open_project(tmp_path)
    assert str(raised.value) == f"{tmp_path / 'project.json'}: {problem}"


@pytest.mark.parametrize("text", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_are_refused(tmp_path: Path, text: str) -> None:
    (tmp_path / "project.json").write_text('{"name": "p", "offset": [0, %s, 0], "scans": []}' % text)
    with pytest.raises(ProjectError, match=r"project.json: offset.1: Input should be (a finite number|less than)"):
        open_project(tmp_path)


def test_every_parameter_has_a_range() -> None:
    for model in (WallParams, OrthoParams):
        for name, info in model.model_fields.items():
            bounds = [m for m in info.metadata if type(m).__name__ in ("Gt", "Ge")]
            assert bounds, f"{model.__name__}.{name} has no lower bound"


def test_a_wall_without_id_is_refused_naming_it(tmp_path: Path) -> None:
    document = _detections_document()
    del document["walls"][1]["id"]
    path = _written(tmp_path, document)
    assert _refusal(path) == f"{path}: walls.1.id: Field required"


def test_a_detection_is_named_by_its_id(tmp_path: Path) -> None:
    document = _detections_document()
    document["detections"][2]["center"] = [1.0, 2.0]
    path = _written(tmp_path, document)
    assert _refusal(path) == f"{path}: detection 'd-2': center.2: Field required"


def test_walls_stay_the_dicts_of_the_contract(tmp_path: Path) -> None:
    path = tmp_path / "detections.json"
    path.write_text(json.dumps(_detections_document() | {"parameters": {"canny_stop": 0.05}}))
    document = read_json_model(path, DetectionsFile, "detections file")
    assert document.walls == WALLS and document.parameters == {"canny_stop": 0.05}


def test_huge_arrays_and_wrong_types(tmp_path: Path) -> None:
    path = tmp_path / "truth.json"
    path.write_text(json.dumps({"objects": [{"id": "t1", "type": "socket", "center": [0.0] * 1_000_000}]}))
    with pytest.raises(AsisError, match=r"truth.json: object 't1': center: Tuple should have at most 3 items"):
        read_json_model(path, TruthFile, "truth file")
    path.write_text(json.dumps({"objects": {"id": "t1"}}))
    with pytest.raises(AsisError, match=r"truth.json: objects: Input should be a valid list$"):
        read_json_model(path, TruthFile, "truth file")
    path.write_text("[]")
    with pytest.raises(AsisError, match=r"truth.json: not a valid document: Input should be a valid dictionary"):
        read_json_model(path, TruthFile, "truth file")


def test_oversized_empty_and_folder_documents(tmp_path: Path) -> None:
    path = tmp_path / "truth.json"
    path.write_text(json.dumps({"objects": []}) + " " * 2000)
    with pytest.raises(AsisError, match=r"truth.json: 0 MB is more than the 0 MB a truth file may have"):
        read_json_model(path, TruthFile, "truth file", max_bytes=1000)
    path.write_text("")
    with pytest.raises(AsisError, match=r"truth.json: not valid JSON \(EOF while parsing"):
        read_json_model(path, TruthFile, "truth file")
    (tmp_path / "folder.json").mkdir()
    with pytest.raises(AsisError, match=r"folder.json: a folder, not a truth file$"):
        read_json_model(tmp_path / "folder.json", TruthFile, "truth file")
    with pytest.raises(AsisError, match=r"absent.json: no such truth file$"):
        read_json_model(tmp_path / "absent.json", TruthFile, "truth file")


def test_a_valid_project_file_reads(tmp_path: Path) -> None:
    _project(tmp_path, PROJECT | {"ortho": {"pixel_size_m": 0.004}})
    record = open_project(tmp_path).record
    assert isinstance(record, ProjectFile) and record.ortho.pixel_size_m == 0.004


@pytest.mark.parametrize(("change", "problem"), [
    ({"width": 0}, "width: Input should be greater than 0"),
    ({"height": 0}, "height: Input should be greater than 0"),
    ({"u": [0, 0, 0]}, "u must be a unit vector (its length is 0)"),
    ({"normal": [0, 2, 0]}, "normal must be a unit vector (its length is 2)"),
    ({"v": [0, 0, 0.5]}, "v must be a unit vector (its length is 0.5)"),
    ({"u": [0.0, 1.0, 0.0]}, "u and normal must be perpendicular (their dot product is 1)"),
])
def test_degenerate_walls_are_refused_naming_the_wall(tmp_path: Path, change: dict, problem: str) -> None:
    document = _detections_document()
    document["walls"][0] |= change
    path = _written(tmp_path, document)
    assert _refusal(path) == f"{path}: wall 'W1': {problem}"


def test_rounded_axes_within_the_tolerance_are_accepted(tmp_path: Path) -> None:
    document = _detections_document()
    document["walls"][0] |= {"u": [-0.9999, 0.0004, 0.0], "normal": [0.0004, 1.0002, 0.0]}
    path = _written(tmp_path, document)
    assert read_json_model(path, DetectionsFile, "detections file").walls[0]["u"] == [-0.9999, 0.0004, 0.0]


ZERO_U = "u must be a unit vector (its length is 0)"


@pytest.mark.parametrize(("change", "option", "problem"), [
    ({"width": 0}, "--bcf", "width: Input should be greater than 0"),
    ({"u": [0, 0, 0]}, "--ifc", ZERO_U), ({"u": [0, 0, 0]}, "--usd", ZERO_U)])
def test_export_of_a_degenerate_wall_is_one_line_and_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], change: dict, option: str, problem: str) -> None:
    from app.cli import main

    document = _detections_document()
    document["walls"][0] |= change
    for detection in document["detections"]:
        detection["status"] = "confirmed"
    path = _written(tmp_path, document)
    out = tmp_path / f"out{option.replace('--', '.')}"
    assert main(["export", "--detections", str(path), option, str(out)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"asis: {path}: wall 'W1': {problem}"]
    assert not out.exists()


def test_truth_normal_must_be_a_unit_vector(tmp_path: Path) -> None:
    path = tmp_path / "truth.json"
    path.write_text(json.dumps({"objects": [{"id": "a", "type": "socket", "center": [0, 0, 1], "normal": [0, 0, 0]}]}))
    with pytest.raises(AsisError) as raised:
        read_json_model(path, TruthFile, "truth file")
    assert str(raised.value) == f"{path}: object 'a': normal: must be a unit vector (its length is 0)"


@pytest.mark.parametrize("change", [{"width": 0.0}, {"u": (0.0, 0.0, 0.0)}, {"normal": (1.0, 0.0, 0.0)}])
def test_a_cached_wall_record_is_checked_as_a_contract_wall(change: dict) -> None:
    from pydantic import ValidationError

    from pipeline.models import WallRecord

    fields = {"id": "W1", "origin": (0.0, 0.0, 0.0), "u": (1.0, 0.0, 0.0), "normal": (0.0, -1.0, 0.0),
              "width": 4.0, "height": 2.7}
    WallRecord(**fields)
    with pytest.raises(ValidationError):
        WallRecord(**(fields | change))


def test_repeated_ids_and_unknown_walls_are_refused_naming_the_id(tmp_path: Path) -> None:
    document = _detections_document()
    first = document["detections"][0]
    twice = {**document, "detections": [first, dict(first)]}
    assert _refusal(_written(tmp_path, twice)) == (
        f"{tmp_path / 'detections.json'}: detections: detection id {first['id']!r} is given twice")
    walls = {**document, "walls": [document["walls"][0], document["walls"][0]]}
    assert _refusal(_written(tmp_path, walls)).endswith(
        f"walls: wall id {document['walls'][0]['id']!r} is given twice")
    stray = {**document, "detections": [{**first, "wall": "nowhere"}]}
    assert _refusal(_written(tmp_path, stray)).endswith(
        f"detections: detection {first['id']!r} is on wall 'nowhere', which the file does not list")


BUILDING = {
    "storeys": [{"id": "S1", "name": "Ground floor", "floor_z": 0.0, "ceiling_z": 2.7}],
    "rooms": [{"id": "S1-R1", "storey": "S1", "name": "Office", "kind": "office",
               "polygon": [[0, 0], [4, 0], [4, 3], [0, 3]], "finish": {"paint": [232, 229, 220]}}],
    "faces": [{"id": "S1-R1-F1", "wall": "S1-W1", "storey": "S1", "room": "S1-R1", "origin": [4, 0, 0],
               "u": [-1, 0, 0], "normal": [0, 1, 0], "width": 4, "height": 2.7, "thickness": 0.3,
               "openings": [{"kind": "window", "u0": 1, "v0": 0.9, "u1": 2, "v1": 2.1}]}],
    "walls": [{"id": "S1-W1", "storey": "S1", "faces": ["S1-R1-F1"], "thickness": 0.3, "outer": True}],
}


def _building_refusal(tmp_path: Path, document: dict) -> str:
    path = tmp_path / "walls_truth.json"
    path.write_text(json.dumps(document))
    with pytest.raises(AsisError) as raised:
        read_json_model(path, BuildingTruth, "building truth")
    return str(raised.value).removeprefix(f"{path}: ")


def test_a_building_truth_reads_and_refuses_dangling_references(tmp_path: Path) -> None:
    path = tmp_path / "ok.json"
    path.write_text(json.dumps(BUILDING))
    truth = read_json_model(path, BuildingTruth, "building truth")
    assert truth.faces[0].v == (0.0, 0.0, 1.0) and not truth.faces[0].openings[0].open
    face = BUILDING["faces"][0]
    assert _building_refusal(tmp_path, BUILDING | {"faces": [face | {"room": "S1-R9"}]}) == (
        "not a valid document: face 'S1-R1-F1' names room 'S1-R9', which is not listed")
    assert _building_refusal(tmp_path, BUILDING | {"faces": [face, face]}) == (
        "not a valid document: face id 'S1-R1-F1' is given twice")
    assert _building_refusal(tmp_path, BUILDING | {"faces": [face | {"u": [0, 1, 0]}]}) == (
        "face 'S1-R1-F1': u and normal must be perpendicular (their dot product is 1)")
