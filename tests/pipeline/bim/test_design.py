"""Reading an as-designed IFC that lies: every corrupt model is one error naming the file and the entity."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import ifcopenshell
import pytest

import pipeline.bim.design
from pipeline.bim.design import COMPONENT_CLASSES, _bounding_boxes, _of_classes, read_design
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.contained import NativeCrash, run_contained
from pipeline.errors import AsisError
from pipeline.library import load_library
from tests.pipeline.bim.test_ifc import WALLS, _detections

ROOT = Path(__file__).resolve().parents[3]
_PLACEMENT = re.compile(r"^#(\d+)=IFCLOCALPLACEMENT\((\$|#\d+),(#\d+)\);$", re.MULTILINE)


@pytest.fixture(scope="module")
def design_text(tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("design") / "design.ifc"
    write_ifc(path, build_ifc(WALLS, _detections(), load_library(), project_name="design"))
    return path.read_text()


def _placements(text: str) -> list[tuple[str, str, str]]:
    """(number, the placement it is relative to or "$", its position) of every IfcLocalPlacement."""
    return _PLACEMENT.findall(text)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _crash(path: Path, library: object, mapping: object, threads: object, *, progress: object = None) -> None:
    os.kill(os.getpid(), signal.SIGSEGV)


def _geometry_without_checks(path: Path) -> int:
    """What read_design did before it checked: IfcOpenShell's geometry straight on the file."""
    model = ifcopenshell.open(str(path))
    return len(_bounding_boxes(model, _of_classes(model, (*COMPONENT_CLASSES, "IfcWall"))))


def test_read_design_runs_the_native_part_contained(tmp_path: Path, design_text: str,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pipeline.bim.design, "_read_design", _crash)
    with pytest.raises(NativeCrash, match=r"^design.ifc: IfcOpenShell crashed reading this file \(SIGSEGV\): the "
                                          "file is corrupt$"):
        read_design(_write(tmp_path, "design.ifc", design_text), load_library())


def test_the_self_placement_does_crash_ifcopenshell_unchecked(tmp_path: Path, design_text: str) -> None:
    """Why the check exists: unchecked, IfcOpenShell dies on it (here in a child, so the test survives)."""
    number, to, relative = _placements(design_text)[0]
    broken = _write(tmp_path, "self.ifc", design_text.replace(
        f"#{number}=IFCLOCALPLACEMENT({to},{relative});", f"#{number}=IFCLOCALPLACEMENT(#{number},{relative});"))
    with pytest.raises(NativeCrash, match=r"self.ifc: IfcOpenShell crashed reading this file \(SIG"):
        run_contained(_geometry_without_checks, broken, path=broken, reader="IfcOpenShell")


def test_a_placement_that_refers_to_itself_is_refused_naming_it(tmp_path: Path, design_text: str) -> None:
    number, to, relative = _placements(design_text)[0]
    broken = design_text.replace(f"#{number}=IFCLOCALPLACEMENT({to},{relative});",
                                 f"#{number}=IFCLOCALPLACEMENT(#{number},{relative});")
    with pytest.raises(AsisError, match=rf"^self.ifc: #{number} IfcLocalPlacement refers to itself$"):
        read_design(_write(tmp_path, "self.ifc", broken), load_library())


def test_a_loop_of_placements_is_refused(tmp_path: Path, design_text: str) -> None:
    (a, to_a, rel_a), (b, to_b, rel_b) = _placements(design_text)[:2]
    broken = (design_text.replace(f"#{a}=IFCLOCALPLACEMENT({to_a},{rel_a});", f"#{a}=IFCLOCALPLACEMENT(#{b},{rel_a});")
              .replace(f"#{b}=IFCLOCALPLACEMENT({to_b},{rel_b});", f"#{b}=IFCLOCALPLACEMENT(#{a},{rel_b});"))
    loop = rf"(#{a} IfcLocalPlacement .*\(#{a} → #{b} → #{a}\)|#{b} IfcLocalPlacement .*\(#{b} → #{a} → #{b}\))"
    with pytest.raises(AsisError, match=rf"^loop.ifc: {loop}$") as raised:
        read_design(_write(tmp_path, "loop.ifc", broken), load_library())
    assert "is part of a loop of references" in str(raised.value)


@pytest.mark.parametrize("where", ["relative_to", "position"])
def test_a_dangling_reference_names_the_entity(tmp_path: Path, design_text: str, where: str) -> None:
    number, to, relative = _placements(design_text)[0]
    replacement = "#99999,{}".format(relative) if where == "relative_to" else f"{to},#99999"
    broken = design_text.replace(f"#{number}=IFCLOCALPLACEMENT({to},{relative});",
                                 f"#{number}=IFCLOCALPLACEMENT({replacement});")
    with pytest.raises(AsisError, match=rf"^dangling.ifc: #{number} IfcLocalPlacement refers to #99999, which the "
                                        "file does not define$"):
        read_design(_write(tmp_path, "dangling.ifc", broken), load_library())


def test_a_placement_without_position_is_refused(tmp_path: Path, design_text: str) -> None:
    number, to, relative = _placements(design_text)[0]
    broken = design_text.replace(f"#{number}=IFCLOCALPLACEMENT({to},{relative});",
                                 f"#{number}=IFCLOCALPLACEMENT({to},$);")
    with pytest.raises(AsisError, match=rf"^empty.ifc: #{number} IfcLocalPlacement has no position"):
        read_design(_write(tmp_path, "empty.ifc", broken), load_library())


@pytest.mark.parametrize("suffix", [".stp", ".step", ".ifc"])
def test_a_truncated_step_file_is_refused_whatever_its_suffix(tmp_path: Path, design_text: str, suffix: str) -> None:
    cut = _write(tmp_path, f"cut{suffix}", design_text[: len(design_text) * 2 // 3])
    with pytest.raises(AsisError, match=rf"^cut{re.escape(suffix)}: not a readable IFC file \(truncated"):
        read_design(cut, load_library())


def test_a_complete_step_file_reads_under_its_other_suffixes(tmp_path: Path, design_text: str) -> None:
    for suffix in (".stp", ".step"):
        design = read_design(_write(tmp_path, f"whole{suffix}", design_text), load_library())
        assert len(design.walls) == 2 and len(design.components) + len(design.not_checked) == 6


def test_not_an_ifc_name_folder_or_header(tmp_path: Path, design_text: str) -> None:
    with pytest.raises(AsisError, match=r"^design.txt: not an IFC file name"):
        read_design(_write(tmp_path, "design.txt", design_text), load_library())
    (tmp_path / "folder.ifc").mkdir()
    with pytest.raises(AsisError, match=r"folder.ifc: a folder, not an IFC file$"):
        read_design(tmp_path / "folder.ifc", load_library())
    with pytest.raises(AsisError, match=r"^headless.ifc: not a readable IFC file \(no ISO-10303-21 header"):
        read_design(_write(tmp_path, "headless.ifc", design_text.split("\n", 1)[1]), load_library())


def test_check_command_on_a_self_referring_placement_exits_2_with_one_line(tmp_path: Path,
                                                                           design_text: str) -> None:
    import json

    from pipeline.models import DetectionsFile

    number, to, relative = _placements(design_text)[0]
    broken = _write(tmp_path, "self.ifc", design_text.replace(
        f"#{number}=IFCLOCALPLACEMENT({to},{relative});", f"#{number}=IFCLOCALPLACEMENT(#{number},{relative});"))
    detections = tmp_path / "detections.json"
    detections.write_text(json.dumps(DetectionsFile(walls=WALLS, detections=_detections()).model_dump()))
    done = subprocess.run([sys.executable, "-m", "app.cli", "check", "--detections", str(detections), "--design",
                           str(broken), "--out", str(tmp_path / "report.json")], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [f"asis: self.ifc: #{number} IfcLocalPlacement refers to itself"]
    assert not (tmp_path / "report.json").exists()
