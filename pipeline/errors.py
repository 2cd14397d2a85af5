"""The one exception family of asis: messages a user can act on.

Only the CLI (`app/cli.py`) and the server turn these into exit codes or browser notifications; the pipeline
raises them at its edges (file readers, parameter checks) and trusts its inputs inside.
"""

from __future__ import annotations

from pathlib import Path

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


class ProjectError(AsisError):
    """A project folder that is missing, malformed or inconsistent."""


class Cancelled(AsisError):
    """The user stopped a long operation."""

    def __init__(self) -> None:
        super().__init__("cancelled")


def describe(error: ValidationError) -> str:
    """The first problem pydantic found, as `field.path: message` for a one-line user error."""
    first = error.errors()[0]
    return f"{'.'.join(str(part) for part in first['loc'])}: {first['msg']}"
