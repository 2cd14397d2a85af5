"""The one exception family of asis: messages a user can act on.

Only the CLI (`app/cli.py`) and the server turn these into exit codes or browser notifications; the pipeline
raises them at its edges (file readers, parameter checks) and trusts its inputs inside.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import ValidationError


class AsisError(Exception):
    """A problem the user can fix: bad input, bad option, missing file."""


class ScanError(AsisError):
    """A scan file that cannot be read; the message names the file and the problem."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path.name}: {problem}")

    def __reduce__(self) -> tuple[type[ScanError], tuple[Path, str]]:
        return type(self), (self.path, self.problem)  # so it crosses a process boundary (pipeline.contained)


class ScratchError(AsisError):
    """The scratch folder a read spills points into could not be made or filled (full, read-only, missing).

    Not a `ScanError`: no scan is at fault, so `--skip-bad` must stop instead of skipping every file.
    """

    def __init__(self, folder: Path | str, problem: str) -> None:
        self.folder = Path(folder)
        self.problem = problem
        super().__init__(f"scratch folder {self.folder}: {problem}")

    def __reduce__(self) -> tuple[type[ScratchError], tuple[Path, str]]:
        return type(self), (self.folder, self.problem)  # it is raised in contained children too


class ProjectError(AsisError):
    """A project folder that is missing, malformed or inconsistent."""


class TileStoreError(AsisError):
    """A tile store (`pipeline.tiles`) of another format version, or a tile file that does not read back."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self) -> tuple[type[TileStoreError], tuple[Path, str]]:
        return type(self), (self.path, self.problem)  # raised in Dask workers that read bands


class Cancelled(AsisError):
    """The user stopped a long operation."""

    def __init__(self) -> None:
        super().__init__("cancelled")


def first_line(error: BaseException, limit: int = 200) -> str:
    """A library's exception as one printable line for a user message (its type when it says nothing)."""
    return printable((str(error).strip().splitlines() or [type(error).__name__])[0][:limit])


def printable(text: str) -> str:
    """`text` with control characters escaped: libraries quote the file's bytes, and a message must stay one
    line and never carry terminal escapes."""
    return "".join(c if c.isprintable() else f"\\x{ord(c):02x}" for c in text)


def os_cause(error: OSError) -> str:
    """The cause of an OS error in the words of `strerror`, lower case: "no space left on device"."""
    text = os.strerror(error.errno) if error.errno else (error.strerror or str(error) or type(error).__name__)
    return text[:1].lower() + text[1:]


def describe(error: ValidationError, raw: Any = None) -> str:
    """The first problem pydantic found as `field.path: problem`; given the document `raw`, an item of a list
    that has a name or id is named by it (`object 'exit_sign': size_mm: Field required`), as a user finds it."""
    first = error.errors(include_url=False)[0]
    location = list(first["loc"])
    message = "unknown key" if first["type"] == "extra_forbidden" else first["msg"]
    if not location:
        return f"not a valid document: {message}"
    node = raw
    for depth, step in enumerate(location):
        if isinstance(step, int) and isinstance(node, list) and 0 <= step < len(node):
            node = node[step]
            label = _label(node)
            if label is not None and depth > 0 and isinstance(location[depth - 1], str):
                field = str(location[depth - 1])
                head = ".".join(str(part) for part in location[: depth - 1] + [field.removesuffix("s")])
                rest = ".".join(str(part) for part in location[depth + 1 :])
                return f"{head} {label!r}: {rest + ': ' if rest else ''}{message}"
        elif isinstance(step, str) and isinstance(node, dict):
            node = node.get(step)
        else:
            break
    return f"{'.'.join(str(part) for part in location)}: {message}"


def _label(item: Any) -> str | None:
    if not isinstance(item, dict):
        return None
    label = item.get("name", item.get("id"))
    return label[:60] if isinstance(label, str) and label else None
