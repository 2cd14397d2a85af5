"""The as-designed model as a prior: library entries for the component types it uses that the library lacks.

The components `asis check` cannot type (`pipeline.bim.typing`: no mapping, class, type object or words
give a library type) are grouped by the kind the design names them (ObjectType, type name, else class and
predefined type). Each new entry takes the median oriented box of its elements as `size_mm` (so its depth
template is that box) and, when the model styles them, a plain colour template of their colour.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np

from pipeline import atomic
from pipeline.bim.design import Design
from pipeline.library import LIBRARY_FILE, Library, check_object_name, load_library
from pipeline.models import LibraryEntry, LibraryFile
from pipeline.report import encode_png

_MM_PER_PX = 5.0


def library_from_design(design: Design, base: Library, folder: Path) -> list[LibraryEntry]:
    """A library for checking a design: `base` plus an entry per component type the design uses that it lacks.

    Args:
        design: the as-designed model (`read_design`); its components of no library type (`not_checked`, as
            `asis check` types them) that have geometry become entries, one per kind the design names.
        base: the library to extend (its files are copied when `folder` is another folder).
        folder: where the library is written (created when missing).

    Returns the new entries (`size_mm` the median box of their elements, in mm; a colour template when the
    model styles them). The library written loads (`load_library`), or `LibraryError` says why.
    """
    known = set(base.names)
    groups: dict[str, list] = {}
    for element in design.not_checked:
        if element.type not in known and element.size is not None:
            groups.setdefault(element.type, []).append(element)
    # checked before anything is written: a type that gives no object name leaves the folder as it was
    names = {kind: check_object_name(re.sub(r"[^a-z0-9]+", "_", kind.lower()).strip("_")[:64]) for kind in groups}
    folder.mkdir(parents=True, exist_ok=True)
    if folder.resolve() != base.folder.resolve():
        for entry in base.entries:
            for name in (entry.colour, entry.depth):
                if name is not None:
                    shutil.copyfile(base.folder / name, folder / name)
    added = []
    for kind, elements in sorted(groups.items()):
        sizes = np.array([sorted(e.size[:2], reverse=True) + [e.size[2]] for e in elements])
        along, across, tall = np.median(sizes, axis=0) * 1000
        name = names[kind]
        colours = [e.colour for e in elements if e.colour is not None]
        colour_file = None
        if colours:
            colour_file = f"{name}_colour.png"
            swatch = np.full((max(2, round(tall / _MM_PER_PX)), max(2, round(along / _MM_PER_PX)), 3),
                             np.median(colours, axis=0)[::-1], np.uint8)
            atomic.write_bytes(folder / colour_file, encode_png(swatch))
        first = elements[0]
        added.append(LibraryEntry(name=name, ifc_class=first.ifc_class,
                                  predefined_type=first.predefined_type or "NOTDEFINED",
                                  size_mm=(round(along, 1), round(tall, 1), round(across, 1)), mm_per_px=_MM_PER_PX,
                                  colour=colour_file))
    document = LibraryFile(objects=[*base.entries, *added]).model_dump(exclude_none=True)
    atomic.write_text(folder / LIBRARY_FILE, json.dumps(document, indent=1) + "\n")
    load_library(folder)
    return added
