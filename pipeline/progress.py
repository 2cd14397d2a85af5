"""Progress reporting and cancellation for long pipeline work.

Pipeline stages take a `Progress` and call `progress.update(stage, fraction)` between chunks; the CLI renders it
as a terminal line, the server as a browser progress bar. Cancelling sets a flag that the next update turns
into `Cancelled`, so work stops at a chunk boundary and never leaves half-written output.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from pipeline.errors import Cancelled

ProgressCallback = Callable[[str, float], None]


class Progress:
    """Forwards (stage, fraction in [0, 1]) to a callback and raises `Cancelled` once cancelled."""

    def __init__(self, callback: ProgressCallback | None = None) -> None:
        self._callback = callback
        self._cancelled = threading.Event()

    def update(self, stage: str, fraction: float) -> None:
        if self._cancelled.is_set():
            raise Cancelled()
        if self._callback is not None:
            self._callback(stage, min(max(fraction, 0.0), 1.0))

    def cancel(self) -> None:
        self._cancelled.set()

    @property
    def cancelled(self) -> bool:
        return self._cancelled.is_set()



class _Within(Progress):
    """A part of another progress's bar: fractions mapped into [start, end] of it, its Cancel the other's."""

    def __init__(self, outer: Progress, start: float, end: float) -> None:
        super().__init__()
        self._outer, self._start, self._end = outer, start, end

    def update(self, stage: str, fraction: float) -> None:
        self._outer.update(stage, self._start + min(max(fraction, 0.0), 1.0) * (self._end - self._start))

    def cancel(self) -> None:
        self._outer.cancel()

    @property
    def cancelled(self) -> bool:
        return self._outer.cancelled


def within(progress: Progress | None, start: float, end: float) -> Progress | None:
    """`progress` for a step that fills [start, end] of its bar (one storey of a stage run in tasks, whose own
    count goes from 0 to 1), or None without one."""
    return None if progress is None else _Within(progress, start, end)
