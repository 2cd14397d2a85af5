"""Per-browser state: who is reviewing and which wall they look at (viser's GUI and camera are per client,
the scene is shared)."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import viser

from pipeline.errors import AsisError
from pipeline.models import Detection

log = logging.getLogger(__name__)


@dataclass
class Session:
    client: viser.ClientHandle
    reviewer: str = ""
    """Asked on connection, stored with every decision."""
    wall: str | None = None
    """The wall this browser works on; None: all walls."""
    editing: str = "Review"
    """The panel whose selected element carries the drag handle (one handle at a time)."""
    on_wall: list[Callable[[], None]] = field(default_factory=list)
    """Called when `wall` changes (the panels list that wall's elements)."""
    on_place: list[Callable[[], None]] = field(default_factory=list)
    """Called when the browser chooses another storey or room (the views close around it)."""
    on_focus: list[Callable[[Detection], None]] = field(default_factory=list)
    """Called when an element is selected (the view shows it)."""

    def choose_wall(self, wall: str | None) -> None:
        self.wall = wall
        for callback in self.on_wall:
            callback()

    def focus(self, element: Detection) -> None:
        for callback in self.on_focus:
            callback(element)

    def tell(self, title: str, body: str, *, error: bool = False) -> None:
        self.client.add_notification(title, body, color="red" if error else None, auto_close_seconds=4.0)


def failure(error: Exception) -> str:
    """What a browser is told about a refused or failed action: an AsisError's own line; for anything else
    (a bug, or a library's error we did not foresee) its type and message, the traceback going to the log."""
    if isinstance(error, AsisError):
        return str(error)
    log.error("unexpected error in a browser action", exc_info=error)
    return f"internal error ({type(error).__name__}: {error}); the server log has the details"


def tell_outcome(client: viser.ClientHandle | None, work: Callable[[], str], done: str, failed: str, *,
                 seconds: float = 4.0) -> bool:
    """Run `work` for a browser and tell it the outcome: the line `work` returns, or why it was refused or
    failed (one line, never a traceback, never silence); False unless it succeeded."""
    try:
        message = work()
    except Exception as error:  # every failure reaches the browser as one line
        if client is not None:
            client.add_notification(failed, failure(error), color="red", auto_close_seconds=seconds)
        return False
    if client is not None:
        client.add_notification(done, message, auto_close_seconds=seconds)
    return True
