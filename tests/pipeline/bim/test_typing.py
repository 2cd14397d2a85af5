"""Design elements typed as a person reading a real model would: class, type object, words, size, mapping."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.bim.typing import ElementFacts, read_mapping, type_element
from pipeline.errors import AsisError
from pipeline.library import load_library

PLATE = (0.086, 0.086, 0.05)


@pytest.mark.parametrize(("facts", "types", "rule"), [
    # Revit's electrical export: the type object says what it is, the size which plate
    (ElementFacts("IfcFlowTerminal", type_class="IfcOutletType", type_name="Duplex Receptacle:Standard",
                  type_predefined="POWEROUTLET", size=PLATE, schema="IFC2X3"), ("socket_1gang",), "type object"),
    (ElementFacts("IfcFlowTerminal", type_class="IfcOutletType", type_name="Quad Receptacle",
                  type_predefined="POWEROUTLET", size=(0.157, 0.086, 0.05), schema="IFC2X3"),
     ("socket_2gang",), "type object"),
    # a switch mis-typed as a light fixture: its words win; 1- and 3-gang plates are one size
    (ElementFacts("IfcFlowTerminal", type_class="IfcLightFixtureType", type_name="Single Pole", size=PLATE,
                  schema="IFC2X3"), ("switch_1gang", "switch_3gang"), "name"),
    (ElementFacts("IfcFlowTerminal", type_class="IfcLightFixtureType", type_name="Switch 3 Gang", size=PLATE,
                  schema="IFC2X3"), ("switch_3gang",), "name"),
    (ElementFacts("IfcFireSuppressionTerminal", predefined_type="USERDEFINED", object_type="EXTINGUISHER"),
     ("extinguisher",), "class"),
    (ElementFacts("IfcFlowTerminal", type_class="IfcFireSuppressionTerminalType", type_predefined="USERDEFINED",
                  type_element_type="Fire Extinguisher", schema="IFC2X3"), ("extinguisher",), "type object"),
    # IFC4 has no IfcSign: a proxy whose ObjectType names the sign
    (ElementFacts("IfcBuildingElementProxy", predefined_type="USERDEFINED", object_type="EXIT_SIGN"),
     ("exit_sign",), "class"),
    (ElementFacts("IfcBuildingElementProxy", predefined_type="USERDEFINED", object_type="Fire extinguisher sign"),
     ("extinguisher_sign",), "class"),
    (ElementFacts("IfcFlowController", type_class="IfcAlarmType", type_predefined="MANUALPULLBOX",
                  type_name="Manual Call Point", schema="IFC2X3"), ("call_point",), "name"),
    # other languages, compounds and gang counts
    (ElementFacts("IfcFlowTerminal", name="Wandsteckdose 2-fach", schema="IFC2X3"), ("socket_2gang",), "name"),
    (ElementFacts("IfcBuildingElementProxy", name="Lichtschalter", size=PLATE), ("switch_1gang", "switch_3gang"),
     "name"),
    (ElementFacts("IfcBuildingElementProxy", name="Prise de courant", size=PLATE), ("socket_1gang",), "name"),
    (ElementFacts("IfcBuildingElementProxy", name="Extintor 6 kg"), ("extinguisher",), "name"),
    (ElementFacts("IfcBuildingElementProxy", predefined_type="USERDEFINED", object_type="Notausgang"),
     ("exit_sign",), "class"),
    (ElementFacts("IfcBuildingElementProxy", name="Emergency exit"), ("exit_sign",), "name"),
])
def test_real_world_devices_get_their_library_type(facts: ElementFacts, types: tuple[str, ...], rule: str) -> None:
    typing = type_element(facts, load_library())
    assert (typing.types, typing.rule) == (types, rule)
    assert 0 < typing.confidence <= 1 and typing.reason


@pytest.mark.parametrize("facts", [
    ElementFacts("IfcFlowController", type_class="IfcProtectiveDeviceType", type_name="Smoke Detector"),
    ElementFacts("IfcBuildingElementProxy", name="Telephone Outlet"),
    ElementFacts("IfcOutlet", predefined_type="DATAOUTLET", name="Data outlet"),
    ElementFacts("IfcDistributionControlElement", name="Thermostat"),
    ElementFacts("IfcFlowTerminal", type_class="IfcAirTerminalType", type_name="Supply Diffuser"),
    ElementFacts("IfcFlowTerminal"),
])
def test_what_fits_no_library_type_is_not_checked(facts: ElementFacts) -> None:
    typing = type_element(facts, load_library())
    assert typing.types == () and typing.rule == "none" and "no library type" in typing.reason


def test_words_against_a_specific_class_only_lower_the_confidence() -> None:
    library = load_library()
    agreed = type_element(ElementFacts("IfcOutlet", predefined_type="POWEROUTLET", name="Socket", size=PLATE), library)
    against = type_element(ElementFacts("IfcOutlet", predefined_type="POWEROUTLET", name="Light switch",
                                        size=PLATE), library)
    assert agreed.types == ("socket_1gang",) and agreed.confidence == 0.95
    assert against.types == ("socket_1gang",) and against.confidence < 0.95 and "switch" in against.reason


@pytest.mark.parametrize("facts", [
    ElementFacts("IfcAirTerminal", name="Supply Air Outlet"),
    ElementFacts("IfcWasteTerminal", name="Floor Drain Outlet"),
    ElementFacts("IfcSensor", name="Flow Switch"),
    ElementFacts("IfcProtectiveDevice", name="Leitungsschutzschalter"),
    ElementFacts("IfcFlowTerminal", type_class="IfcAirTerminalType", type_name="Grille de sortie d'air"),
    ElementFacts("IfcLightFixture", name="Emergency Escape Luminaire"),
    ElementFacts("IfcBuildingElementProxy", name="Panneau acoustique", size=(0.6, 0.6, 0.04)),
    ElementFacts("IfcBuildingElementProxy", name="Typenschild"),
    ElementFacts("IfcBuildingElementProxy", name="Exit sign", size=(0.6, 0.6, 0.04)),  # no library sign that big
    ElementFacts("IfcAlarm", type_class="IfcAlarmType", type_predefined="SIREN", name="Sounder"),
    ElementFacts("IfcOutlet", type_class="IfcOutletType", type_predefined="DATAOUTLET", name="RJ45"),
])
def test_words_of_other_trades_and_specific_classes_type_nothing(facts: ElementFacts) -> None:
    """What review of real models showed: air, waste and sensor terminals named 'outlet' or 'switch', panels
    and nameplates, an IFC4 type object's predefined type on an untyped occurrence."""
    assert type_element(facts, load_library()).types == ()


def test_an_entry_made_from_a_design_kind_types_that_kind() -> None:
    from dataclasses import replace

    from pipeline.bim.typing import kind_name
    from pipeline.models import LibraryEntry

    smoke = ElementFacts("IfcFlowController", type_class="IfcProtectiveDeviceType", type_name="Smoke Detector:Std",
                         name="Smoke Detector:Std:728004", size=(0.1, 0.05, 0.1))
    library = load_library()
    assert type_element(smoke, library).types == ()
    extended = replace(library, entries=(*library.entries, LibraryEntry(name=kind_name(smoke), size_mm=(100, 100, 50),
                                                                         ifc_class="IfcFlowController")))
    assert type_element(smoke, extended).types == ("smoke_detector_std",)


def _mapping(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mapping.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_mapping_file_overrides_the_rules(tmp_path: Path) -> None:
    library = load_library()
    mapping = read_mapping(_mapping(tmp_path, """
[[map]]
class = "IfcFlowTerminal"
type_name = "single pole*"
type = "switch_3gang"

[[map]]
name = "*smoke*"
type = "ignore"
"""), library)
    switch = ElementFacts("IfcFlowTerminal", type_class="IfcLightFixtureType", type_name="Single Pole", size=PLATE)
    mapped = type_element(switch, library, mapping)
    assert (mapped.types, mapped.rule, mapped.reason) == (("switch_3gang",), "mapping", "mapping.toml map[0]")
    ignored = type_element(ElementFacts("IfcSwitchingDevice", name="Smoke switch"), library, mapping)
    assert ignored.types == () and ignored.rule == "mapping"
    other = type_element(ElementFacts("IfcFlowTerminal", type_class="IfcLightFixtureType", type_name="Three-Way",
                                      size=PLATE), library, mapping)
    assert other.rule == "name", "rules that do not match leave the typing to the usual rules"


@pytest.mark.parametrize(("text", "message"), [
    ("[[map]\nclass = 'x'", r"mapping.toml: not a TOML mapping file \(.*line 1"),
    ("[[map]]\nclass = 'IfcFlowTerminal'\ntype = 'toaster'", "mapping.toml: map\\[0\\] names type 'toaster', which "
                                                            "the library does not have"),
    ("[[map]]\nklass = 'IfcFlowTerminal'\ntype = 'socket_1gang'", "mapping.toml: map.0.klass: unknown key"),
    ("title = 'nothing'", "mapping.toml: .*map"),
    ("[[map]]\ntype = 'socket_1gang'", "mapping.toml: .*at least one of class"),
])
def test_a_bad_mapping_file_is_one_line_naming_it(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(AsisError, match=message):
        read_mapping(_mapping(tmp_path, text), load_library())
