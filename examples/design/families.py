"""The Revit families an as-designed model of the example building is drawn with, and how Revit's IFC2X3
exporter writes each of them.

What a real export looks like (measured on Revit samples, e.g. `duplex.ifc` of the shared data): occurrences
named `Family:Type:ElementId` with `ObjectType` `Family:Type` and `Tag` the element id; a type object per
family type named `Family:Type`, its `ElementType` the type name. IFC2X3 has no IfcOutlet, IfcSwitchingDevice
or IfcAlarm occurrence class: MEP devices are IfcFlowTerminal / IfcFlowController typed by an IfcXxxType that
carries the predefined type, and the exporter picks the type class from the Revit category, not from what the
device is — a light switch (category Lighting Devices) comes out typed by an IfcLightFixtureType, a smoke
detector by an IfcProtectiveDeviceType. Generic models (signs, data outlets) become IfcBuildingElementProxy.
So a reader has to type devices from their type object and names, which is what these models test.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

DesignFile = Literal["ARCH.ifc", "ELEC.ifc"]
ARCH: DesignFile = "ARCH.ifc"
ELEC: DesignFile = "ELEC.ifc"


@dataclass(frozen=True)
class Family:
    """One Revit family type and the IFC2X3 entities its instances are exported as."""

    kind: str
    """A library type (`static/library/library.json`), or an item the library lacks (not checked)."""
    file: DesignFile
    """The discipline model that carries it."""
    ifc_class: str
    """The occurrence's IFC2X3 class."""
    type_class: str | None
    """The type object's IFC2X3 class; None: the occurrence has no type."""
    predefined_type: str | None
    """Of the type object."""
    family: str
    type_name: str
    size_m: tuple[float, float]
    """Width (along the face) and height of the body, metres, when the built object gives none."""
    depth_m: float
    """Body depth out of its face (or down from the ceiling), with the back box Revit families model."""
    element_type: str | None = None
    """IfcElementType.ElementType; None: the type name."""
    object_type: str | None = None
    """Occurrence ObjectType; None: `Family:Type`."""
    library: bool = True
    """False: an item with no library type, which a Scan-vs-BIM check reports as not checked."""

    @property
    def name(self) -> str:
        """The type object's name, `Family:Type`."""
        return f"{self.family}:{self.type_name}"


_SOCKET = ("IfcFlowTerminal", "IfcOutletType", "POWEROUTLET")
_SWITCH = ("IfcFlowTerminal", "IfcLightFixtureType", "NOTDEFINED")  # the exporter's mis-typing of switches
_SIGN = ("IfcBuildingElementProxy", "IfcBuildingElementProxyType", "NOTDEFINED")

FAMILIES: dict[str, tuple[Family, ...]] = {
    "socket_1gang": (Family("socket_1gang", ELEC, *_SOCKET, "Duplex Receptacle", "Standard", (0.086, 0.086), 0.052),),
    "socket_2gang": (Family("socket_2gang", ELEC, *_SOCKET, "Quad Receptacle", "Standard", (0.157, 0.086), 0.055),),
    "socket_3gang": (Family("socket_3gang", ELEC, *_SOCKET, "Receptacle 3 Gang", "Switched", (0.228, 0.086),
                            0.058),),
    # "Three-Way" is a one-gang switch wired from two places: a name with "three" that is not a 3-gang switch
    "switch_1gang": (Family("switch_1gang", ELEC, *_SWITCH, "Lighting Switch", "Single Pole", (0.086, 0.086), 0.045),
                     Family("switch_1gang", ELEC, *_SWITCH, "Lighting Switch", "Three-Way", (0.086, 0.086), 0.045)),
    "switch_3gang": (Family("switch_3gang", ELEC, *_SWITCH, "Lighting Switch", "Switch 3 Gang", (0.086, 0.086),
                            0.048),),
    "extinguisher": (Family("extinguisher", ARCH, "IfcFlowTerminal", "IfcFireSuppressionTerminalType", "USERDEFINED",
                            "Fire Extinguisher", "6kg Dry Powder", (0.17, 0.56), 0.19,
                            element_type="Fire Extinguisher"),),
    "call_point": (Family("call_point", ARCH, "IfcDistributionControlElement", "IfcAlarmType", "MANUALPULLBOX",
                          "Manual Call Point", "Standard", (0.089, 0.093), 0.06),),
    "exit_sign": (Family("exit_sign", ARCH, *_SIGN, "Exit Sign", "Running Man", (0.3, 0.15), 0.004,
                         object_type="EXIT_SIGN"),),
    "extinguisher_sign": (Family("extinguisher_sign", ARCH, *_SIGN, "Safety Sign", "Fire Extinguisher", (0.15, 0.15),
                                 0.004, object_type="Fire extinguisher sign"),),
    "call_point_sign": (Family("call_point_sign", ARCH, *_SIGN, "Safety Sign", "Fire Alarm Call Point", (0.15, 0.15),
                               0.004, object_type="Fire alarm call point sign"),),
    "smoke_detector": (Family("smoke_detector", ELEC, "IfcFlowController", "IfcProtectiveDeviceType", "USERDEFINED",
                              "Smoke Detector", "Photoelectric", (0.12, 0.12), 0.05, element_type="Smoke Detector",
                              library=False),),
    # a data outlet has a socket's plate: only its type and names tell it apart
    "data_outlet": (Family("data_outlet", ELEC, "IfcBuildingElementProxy", "IfcBuildingElementProxyType",
                           "NOTDEFINED", "Telephone Outlet", "RJ45 Double", (0.086, 0.086), 0.047,
                           object_type="Telephone Outlet", library=False),),
    "thermostat": (Family("thermostat", ELEC, "IfcDistributionControlElement", None, None, "Thermostat",
                          "Programmable", (0.12, 0.09), 0.032, library=False),),
}
"""Family types by kind; a kind with several is drawn with one of them per instance."""

UNCHECKED_KINDS = tuple(kind for kind, families in FAMILIES.items() if not families[0].library)
"""Kinds the library lacks: in the design, not on the scans' checklist."""
