"""Pydantic records shared by the pipeline, the CLI and the app; each field documents its units."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

PROJECT_SCHEMA_VERSION = 1


class ScanRecord(BaseModel):
    """One scan of a project, as read at `asis init`."""

    model_config = ConfigDict(extra="forbid")

    name: str
    """Unique within the project: file name, `#k` for the k-th scan of a multi-scan E57."""
    path: str
    """Source file, relative to the project folder when inside it, else absolute."""
    index_in_file: int = 0
    points: int
    """Points kept (after dropping non-finite ones)."""
    has_colour: bool
    origin: tuple[float, float, float] | None = None
    """Scanner position, world metres."""
    dropped_nonfinite: int = 0
    warnings: list[str] = Field(default_factory=list)
    source_size: int
    """Bytes of the source file when read: the cache is rebuilt when it changes."""
    source_mtime_ns: int


class ProjectFile(BaseModel):
    """`project.json`: what a project is made of. Everything derived lives in `cache/`."""

    model_config = ConfigDict(extra="forbid")

    schema_version: Literal[1] = PROJECT_SCHEMA_VERSION
    name: str
    offset: tuple[float, float, float]
    """World offset, metres: world = local + offset. Local coordinates are float32."""
    scans: list[ScanRecord]
    library: str | None = None
    """Object library folder (DESIGN.md §4.3), relative to the project folder when inside it."""
