"""Per-browser state: who is reviewing and which wall they look at (viser's GUI and camera are per client,
the scene is shared)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import viser

from pipeline.errors import AsisError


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

    def choose_wall(self, wall: str | None) -> None:
        self.wall = wall
        for callback in self.on_wall:
            callback()

    def tell(self, title: str, body: str, *, error: bool = False) -> None:
        self.client.add_notification(title, body, color="red" if error else None, auto_close_seconds=4.0)


def tell_outcome(client: viser.ClientHandle | None, work: Callable[[], str], done: str, failed: str, *,
                 seconds: float = 4.0) -> bool:
    """Run `work` for a browser and tell it the outcome: the line `work` returns, or the AsisError that refused
    it (one line naming the problem, never a traceback); False when refused."""
    try:
        message = work()
    except AsisError as error:
        if client is not None:
            client.add_notification(failed, str(error), color="red", auto_close_seconds=seconds)
        return False
    if client is not None:
        client.add_notification(done, message, auto_close_seconds=seconds)
    return True
