"""Design element → library type, as a person reading a real model would decide it (issue 13).

Real designs never say what our exporter writes: Revit types a socket `IfcFlowTerminal` with an `IfcOutletType`
POWEROUTLET named after its family, a light switch `IfcFlowTerminal` with an `IfcLightFixtureType` "Single
Pole", an extinguisher `IfcFireSuppressionTerminal` USERDEFINED with ObjectType "EXTINGUISHER". So the rules, in
the order a person applies them:

1. **mapping** — the user's mapping file (`--map mapping.toml`), when one of its patterns matches;
2. **class** — a library entry `asis library from-design` made from this very kind; else the element's class
   and predefined type (an IFC4 occurrence's NOTDEFINED takes its type object's) are those of library entries;
3. **type object** — so are those of its type object (`IfcRelDefinesByType`: `IfcOutletType` → `IfcOutlet`);
4. **name** — keywords in its Name, ObjectType, Description and its type's name, in the usual languages, for
   an element whose class says no more than "a device" (IFC2X3's IfcFlowTerminal, proxies) or a switch
   exported as a light fixture; against a specific class they only lower the confidence (an IfcAirTerminal
   "Supply Air Outlet" is no socket);
5. **size** — among the library entries of the kind found, those of the element's size (1-, 2-, 3-gang
   plates); none when no entry is near its size.

The library itself says which kind each entry is (its class, predefined type and the words of its name), so a
library of other types is read the same way. An element no rule types is *not checked*, never *missing*.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import functools
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from pipeline.bim.ifc import ifc_class_for
from pipeline.errors import AsisError, describe, os_cause
from pipeline.library import Library
from pipeline.models import LibraryEntry

_KEYWORDS: dict[str, tuple[str, ...]] = {
    "socket": ("socket", "outlet", "receptacle", "power point", "gpo", "steckdose", "schuko", "prise", "enchufe",
               "tomacorriente", "toma de corriente", "presa", "stopcontact", "gniazdo"),
    "switch": ("switch", "single pole", "three-way", "3-way", "four-way", "dimmer", "schalter", "taster",
               "interrupteur", "interruptor", "apagador", "interruttore", "schakelaar", "łącznik", "wyłącznik"),
    "extinguisher": ("extinguisher", "fireextinguisher", "feuerlöscher", "feuerloescher", "handfeuerlöscher",
                     "extincteur", "extintor", "estintore", "brandblusser", "gaśnica"),
    "call_point": ("call point", "callpoint", "manual alarm", "manual call", "break glass", "breakglass",
                   "pull station", "manual pull", "pullbox", "pull box", "druckknopfmelder", "handfeuermelder",
                   "déclencheur manuel", "declencheur manuel", "pulsador", "avvisatore manuale", "handmelder"),
    "sign": ("sign", "safetysign", "signage", "pictogram", "schild", "rettungszeichen", "sicherheitszeichen",
             "signalétique", "señal", "senal", "cartel", "cartello"),
    "exit": ("exit", "escape", "egress", "notausgang", "fluchtweg", "rettungsweg", "sortie de secours",
             "salida de emergencia", "uscita di sicurezza", "nooduitgang"),
    "not_power": ("telephone", "phone", "data", "network", "rj45", "tv", "antenna", "coax", "television",
                  "usb only", "fernmelde", "telefon", "daten", "prise rj", "speaker", "lautsprecher"),
}
"""The kinds a person recognises in words. `not_power` marks outlets that are not power sockets (telephone,
data): 'outlet' alone does not make a socket of them."""
_GANG_WORDS = {"3gang": (r"\b3[ -]?gang", r"\bthree[ -]gang", r"\btriple\b", r"\b3[ -]?fach", r"\bdreifach"),
               "2gang": (r"\b2[ -]?gang", r"\btwo[ -]gang", r"\bquad\b", r"\btwin\b", r"\b2[ -]?fach", r"\bzweifach"),
               "1gang": (r"\b1[ -]?gang", r"\bone[ -]gang", r"\bsingle[ -]gang", r"\b1[ -]?fach", r"\beinfach")}
"""Gang counts in words; 'duplex' is the ordinary one-gang North-American receptacle, so it is no count."""
_COMPOUND_ENDS = frozenset({"steckdose", "schalter", "taster", "feuerlöscher", "feuerloescher", "druckknopfmelder",
                            "handfeuermelder"})
_HEADS = ("sign", "call_point", "extinguisher", "switch", "socket")
"""When words name several kinds, the first here is what the element is: an 'extinguisher sign' is a sign."""
_NOT_POWER_PREDEFINED = ("DATAOUTLET", "TELEPHONEOUTLET", "AUDIOVISUALOUTLET", "COMMUNICATIONSOUTLET")
_SIZE_TOLERANCE_M = 0.03
_UNTYPED_PREDEFINED = (None, "", "NOTDEFINED", "USERDEFINED")
_GENERIC_CLASSES = ("IfcFlowTerminal", "IfcFlowController", "IfcDistributionControlElement", "IfcDistributionElement",
                    "IfcBuildingElementProxy", "IfcFurnishingElement", "IfcEnergyConversionDevice",
                    "IfcElementAssembly")
"""Occurrence classes that say only 'a device' (IFC2X3's flow terminals, proxies): their words may say which."""
_GENERIC_TYPES = ("IfcBuildingElementProxyType", "IfcFurnitureType", "IfcFurnishingElementType",
                  "IfcDistributionElementType", "IfcDistributionControlElementType", "IfcFlowTerminalType")
_ELEMENT_ID = re.compile(r"[:\s#-]*\d{4,}$")


@dataclass(frozen=True)
class ElementFacts:
    """What a model says about one element, as read by `pipeline.bim.design` (no IfcOpenShell objects)."""

    ifc_class: str
    predefined_type: str | None = None
    object_type: str | None = None
    name: str = ""
    description: str | None = None
    type_class: str | None = None
    """Class of its type object (`IfcOutletType`), when it has one."""
    type_name: str | None = None
    type_predefined: str | None = None
    type_element_type: str | None = None
    size: tuple[float, float, float] | None = None
    """Width along its face, height, depth in metres (its oriented box), when it has geometry."""
    schema: str = "IFC4"
    """The model's schema: what our own exporter writes for an entry depends on it (signs in IFC4)."""

    def words(self) -> str:
        """Everything a person reads about the element, lower case."""
        parts = (self.name, self.object_type, self.description, self.type_name, self.type_element_type)
        return " ".join(p for p in parts if p).lower().replace("_", " ")


@dataclass(frozen=True)
class Typing:
    """How a design element was typed."""

    types: tuple[str, ...]
    """Library types it may be, best first; empty when it is not checked. Several when the model cannot tell
    them apart (a switch of the size of both the 1-gang and the 3-gang entries)."""
    rule: str
    """`mapping`, `class`, `type object`, `name`, or `none`."""
    confidence: float
    """How sure, 0–1: a matched mapping or class 1.0 / 0.95, words 0.8, words against the class 0.6; divided
    among the types left when size cannot choose."""
    reason: str
    """One line a reviewer reads: what in the model decided it."""

    @property
    def type(self) -> str | None:
        return self.types[0] if self.types else None


class MappingRule(BaseModel):
    """One `[[map]]` table of a mapping file: glob patterns (case-insensitive) that all must match."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    ifc_class: str | None = Field(default=None, alias="class")
    type_name: str | None = None
    object_type: str | None = None
    name: str | None = None
    predefined_type: str | None = None
    type: str = Field(min_length=1)
    """A library type, or `ignore` (not checked)."""

    @model_validator(mode="after")
    def _some_pattern(self) -> MappingRule:
        if all(p is None for p in (self.ifc_class, self.type_name, self.object_type, self.name,
                                   self.predefined_type)):
            raise ValueError("a rule needs at least one of class, type_name, object_type, name, predefined_type")
        return self

    def matches(self, facts: ElementFacts) -> bool:
        wanted = ((self.ifc_class, facts.ifc_class), (self.type_name, facts.type_name),
                  (self.object_type, facts.object_type), (self.name, facts.name),
                  (self.predefined_type, facts.predefined_type or facts.type_predefined))
        return all(pattern is None or fnmatch.fnmatchcase((value or "").lower(), pattern.lower())
                   for pattern, value in wanted)


class Mapping(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    map: list[MappingRule] = Field(min_length=1)
    file: str = ""


IGNORE = "ignore"


def read_mapping(path: Path, library: Library) -> Mapping:
    """A mapping file (TOML, `[[map]]` tables of `class` / `type_name` / `object_type` / `name` /
    `predefined_type` glob patterns and the library `type` they mean), refused with one line naming the file
    and the entry when it does not parse, has unknown keys, or names a type the library lacks."""
    try:
        document = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise AsisError(f"{path}: cannot read this mapping file ({os_cause(error)})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise AsisError(f"{Path(path).name}: not a TOML mapping file ({error})") from None
    try:
        mapping = Mapping.model_validate({**document, "file": Path(path).name})
    except ValidationError as error:
        raise AsisError(f"{Path(path).name}: {describe(error, document)}") from None
    for index, entry in enumerate(mapping.map):
        if entry.type != IGNORE and library.entry(entry.type) is None:
            raise AsisError(f"{Path(path).name}: map[{index}] names type {entry.type!r}, which the library does not "
                            f"have ({', '.join(library.names)}, or {IGNORE})")
    return mapping


def type_element(facts: ElementFacts, library: Library, mapping: Mapping | None = None) -> Typing:
    """The library type(s) of a design element by the rules of the module docstring."""
    if mapping is not None:
        for index, entry in enumerate(mapping.map):
            if entry.matches(facts):
                where = f"{mapping.file} map[{index}]"
                if entry.type == IGNORE:
                    return Typing((), "mapping", 1.0, f"{where}: ignore")
                return Typing((entry.type,), "mapping", 1.0, where)
    size = None if facts.size is None else (round(facts.size[0], 3), round(facts.size[1], 3), round(facts.size[2], 3))
    return _typed_by_rules(dataclasses.replace(facts, name=_ELEMENT_ID.sub("", facts.name), size=size), library)


@functools.lru_cache(maxsize=4096)
def _typed_by_rules(facts: ElementFacts, library: Library) -> Typing:
    """The rules after the mapping file, cached: a model repeats a few kinds thousands of times (the element
    id Revit appends to each name, 'Duplex Receptacle:Standard:728001', and sizes below a mm do not count)."""
    named = library.entry(kind_name(facts))
    if named is not None:  # an entry `asis library from-design` made for this very kind
        return Typing((named.name,), "class", 1.0, f"library entry {named.name} made from this kind")
    words = facts.words()
    kinds = _kinds_in_words(words)
    said = _head(kinds)
    if "not_power" in kinds and said == "socket":
        said = None  # a telephone or data outlet
    predefined = facts.predefined_type if facts.predefined_type not in _UNTYPED_PREDEFINED[:3] else \
        facts.type_predefined  # IFC4 puts it on the type object; an occurrence's own wins unless NOTDEFINED
    by_class = _entries_of_class(facts.ifc_class, predefined, facts.object_type, library, facts.schema)
    rule, confidence, reason = "class", 0.95, f"{facts.ifc_class} {predefined or ''}".strip()
    if not by_class and facts.type_class:
        by_class = _entries_of_class(_instance_class(facts.type_class), facts.type_predefined,
                                     facts.type_element_type, library, facts.schema)
        rule, reason = "type object", f"{facts.type_class} {facts.type_predefined or ''} {facts.type_name or ''}"
    if said is not None and said != _common_kind(by_class):
        entries = [e for e in library.entries if said in _entry_kinds(e) | {_head(_entry_kinds(e))}]
        if entries and not by_class and _words_may_type(facts, said, library):
            by_class, rule, confidence, reason = entries, "name", 0.8, f"words '{_matched_word(words, said)}'"
        elif entries and by_class:
            confidence, reason = 0.6, f"{reason}, though its words say '{_matched_word(words, said)}'"
    if said is None and "not_power" in kinds:
        by_class = [e for e in by_class if "socket" not in _entry_kinds(e)]
    if not by_class:
        return Typing((), "none", 0.0, f"no library type for {facts.ifc_class}"
                      + (f" typed {facts.type_class} '{facts.type_name}'" if facts.type_class else "")
                      + (f" '{facts.name}'" if facts.name else ""))
    candidates = _by_size(_by_words(by_class, words), facts.size)
    if not candidates:
        return Typing((), "none", 0.0, f"{reason.strip()}: its size fits no library entry of that kind")
    return Typing(tuple(e.name for e in candidates), rule, round(confidence / len(candidates), 3), reason.strip())


def kind_name(facts: ElementFacts) -> str:
    """What the design calls an element's kind as a library object name: its ObjectType (Revit's
    'Family:Type'), else its type object's name, else CLASS_PREDEFINEDTYPE, in lower case, `_` between words."""
    if facts.object_type and facts.predefined_type in _UNTYPED_PREDEFINED:
        kind = facts.object_type
    elif facts.type_name:
        kind = facts.type_name
    else:
        kind = f"{facts.ifc_class}.{facts.predefined_type}" if facts.predefined_type else facts.ifc_class
    return re.sub(r"[^a-z0-9]+", "_", _ELEMENT_ID.sub("", kind).lower()).strip("_")[:64]


def _words_may_type(facts: ElementFacts, said: str, library: Library) -> bool:
    """Words name the kind only of an element whose class says nothing more specific: a generic occurrence
    class with no type object or a generic one (Revit's IFC2X3 devices), or a switch exported as a light
    fixture (Revit's known mis-typing), or one of the class the kind's entries have. An IfcAirTerminal 'Supply
    Air Outlet' is no socket, an IfcSensor 'Flow Switch' no switch."""
    if facts.ifc_class in _GENERIC_CLASSES and (facts.type_class is None or facts.type_class in _GENERIC_TYPES):
        return True
    classes = {entry.ifc_class for entry in library.entries if said in _entry_kinds(entry)}
    if facts.ifc_class in classes or (facts.type_class and _instance_class(facts.type_class) in classes):
        return True  # the class is the kind's, another predefined type of it (MANUALPULLBOX for BREAKGLASSBUTTON)
    light = facts.ifc_class == "IfcLightFixture" or facts.type_class == "IfcLightFixtureType"
    return light and said == "switch" and facts.ifc_class in (*_GENERIC_CLASSES, "IfcLightFixture")


def _instance_class(type_class: str) -> str:
    """`IfcOutletType` → `IfcOutlet` (IFC names each type object after its occurrence class)."""
    return type_class[:-4] if type_class.endswith("Type") else type_class[:-5] if type_class.endswith("Style") \
        else type_class


def _entries_of_class(ifc_class: str, predefined: str | None, object_type: str | None, library: Library,
                      schema: str) -> list[LibraryEntry]:
    """Library entries of this class and predefined type, as the library declares them or as our exporter
    writes them in `schema`; USERDEFINED ones only when the ObjectType's words name the entry's kind (a proxy
    says nothing by its class)."""
    if predefined in _NOT_POWER_PREDEFINED:
        return []
    found = []
    wanted = ifc_class.lower()
    for entry, classes in _entry_classes(library, schema):
        for entry_class, entry_predefined in classes:
            if entry_class != wanted:
                continue
            if predefined in _UNTYPED_PREDEFINED and entry_predefined in _UNTYPED_PREDEFINED:
                said = _kind_in_words((object_type or "").lower().replace("_", " "))
                agrees = said is not None and said == _head(_entry_kinds(entry))
            else:
                agrees = predefined in _UNTYPED_PREDEFINED or entry_predefined == predefined
            if agrees and entry not in found:
                found.append(entry)
    return found


@functools.lru_cache(maxsize=64)
def _entry_classes(library: Library, schema: str) -> tuple[tuple[LibraryEntry, frozenset[tuple[str, str]]], ...]:
    """Each entry with its (class in lower case, predefined type) as declared and as exported in `schema`."""
    table = []
    for entry in library.entries:
        exported_class, exported_predefined, _ = ifc_class_for(entry.name, library, schema)
        table.append((entry, frozenset({(entry.ifc_class.lower(), entry.predefined_type),
                                        (exported_class.lower(), exported_predefined)})))
    return tuple(table)


def _entry_kinds(entry: LibraryEntry) -> frozenset[str]:
    return _kinds_in_words(entry.name.lower().replace("_", " "))


def _common_kind(entries: Sequence[LibraryEntry]) -> str | None:
    heads = {_head(_entry_kinds(e)) for e in entries}
    return heads.pop() if len(heads) == 1 else None


@functools.lru_cache(maxsize=8192)
def _kinds_in_words(words: str) -> frozenset[str]:
    """The kinds whose keywords `words` holds (cached: a model repeats its names thousands of times)."""
    return frozenset(kind for kind, pattern in _PATTERNS.items() if pattern.search(words))


def _kind_in_words(words: str) -> str | None:
    return _head(_kinds_in_words(words))


def _head(kinds: frozenset[str] | set[str]) -> str | None:
    if "exit" in kinds:
        kinds = kinds | {"sign"}
    return next((kind for kind in _HEADS if kind in kinds), None)


def _word_pattern(key: str) -> str:
    """`key` as a word (plurals allowed); German device words also end compounds ('Lichtschalter',
    'Wandsteckdose')."""
    start = "" if key in _COMPOUND_ENDS else r"(?<![a-zäöüß])"
    return rf"{start}{re.escape(key)}(?:s|es|e|n|en)?(?![a-zäöüß])"


_PATTERNS = {kind: re.compile("|".join(_word_pattern(key) for key in keys)) for kind, keys in _KEYWORDS.items()}


def _has_word(words: str, key: str) -> bool:
    return re.search(_word_pattern(key), words) is not None


def _matched_word(words: str, kind: str) -> str:
    keys = _KEYWORDS["exit"] + _KEYWORDS["sign"] if kind == "sign" else _KEYWORDS[kind]
    return next((key for key in keys if _has_word(words, key)), kind)


def _by_words(entries: list[LibraryEntry], words: str) -> list[LibraryEntry]:
    """The entries whose name shares most of the element's kinds and gang count (an 'extinguisher sign' is the
    extinguisher sign, not the exit sign); all of them when words do not choose."""
    said = set(_kinds_in_words(words)) | {gang for gang, patterns in _GANG_WORDS.items()
                                          if any(re.search(p, words) for p in patterns)}
    if "exit" in said:
        said.add("sign")
    if not said:
        return entries

    def shared(entry: LibraryEntry) -> int:
        gangs = {gang for gang in _GANG_WORDS if gang in entry.name.lower().replace("_", "")}
        kinds = _entry_kinds(entry) | gangs
        return len(said & kinds) - len(kinds - said)

    best = max(shared(e) for e in entries)
    return [e for e in entries if shared(e) == best]


def _by_size(entries: list[LibraryEntry], size: tuple[float, float, float] | None) -> list[LibraryEntry]:
    """The entries whose face (width × height) is closest to the element's; none when no entry is within 9 cm
    of it; all of them when the element has no size."""
    if size is None or not entries:
        return entries
    face = np.sort(np.asarray(size[:2], float))[::-1]

    def mismatch(entry: LibraryEntry) -> float:
        wanted = np.sort(np.asarray(entry.size_mm[:2], float) / 1000)[::-1]
        return float(np.abs(face - wanted).max())

    best = min(mismatch(e) for e in entries)
    if best > _SIZE_TOLERANCE_M * 3:
        return []  # a 0.6 m panel is no 150 mm sign
    return [e for e in entries if mismatch(e) <= best + 0.005]
