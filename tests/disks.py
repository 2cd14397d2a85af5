"""Real faulty disks for tests: a tiny tmpfs that fills up, and a read-only one.

Mounting needs root (or CAP_SYS_ADMIN), which our machines and CI have: there a missing mount is a failure,
elsewhere a skip that says why.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest


@contextmanager
def tmpfs(folder: Path, *, size_kb: int = 1024, read_only: bool = False) -> Iterator[Path]:
    """`folder` as a fresh tmpfs of `size_kb`, read-only if asked; unmounted afterwards."""
    folder.mkdir(parents=True, exist_ok=True)
    options = f"size={size_kb}k" + (",ro" if read_only else "")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True,
                          text=True, check=False)
    if done.returncode != 0:
        reason = f"cannot mount a tmpfs at {folder}: {done.stderr.strip() or done.returncode}"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def fill(disk: Path, *, leave_kb: int) -> None:
    """Fill `disk` with a file until about `leave_kb` kB stay free."""
    stats = os.statvfs(disk)
    free = stats.f_bavail * stats.f_frsize - leave_kb * 1024
    if free > 0:
        (disk / "filler").write_bytes(b"\0" * free)


def contents(disk: Path) -> list[str]:
    """Every path under `disk` except the filler, hidden ones included."""
    return sorted(str(p.relative_to(disk)) for p in disk.rglob("*") if p.name != "filler")
