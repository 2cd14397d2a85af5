"""The message helpers every reader shares: one printable line, one wording of OS causes."""

from __future__ import annotations

from pipeline import atomic
from pipeline.errors import first_line, os_cause, printable


def test_first_line_is_one_printable_line_without_terminal_escapes() -> None:
    error = RuntimeError("  bad \x1b[31mheader\x07\nsecond line")
    assert first_line(error) == "bad \\x1b[31mheader\\x07"
    assert first_line(RuntimeError("")) == "RuntimeError"
    assert len(first_line(ValueError("x" * 1000))) == 200


def test_printable_escapes_every_control_character() -> None:
    assert printable("a\tb\rc\x7f") == "a\\x09b\\x0dc\\x7f"


def test_os_causes_read_the_same_for_readers_and_writers() -> None:
    error = PermissionError(13, "Permission denied", "/data/scan.ply")
    assert os_cause(error) == "permission denied"
    assert atomic.os_cause is os_cause  # the writers' name still works
