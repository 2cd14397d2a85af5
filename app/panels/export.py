"""Export panel: the confirmed elements downloaded to this browser as JSON, IFC or USDZ."""

from __future__ import annotations

from collections.abc import Callable

import viser

from app.project_session import ExportKind
from app.session import failure


def populate_export(gui: viser.GuiApi, build: Callable[[ExportKind], tuple[str, bytes]]) -> None:
    buttons: dict[ExportKind, viser.GuiButtonHandle] = {
        "json": gui.add_button("Download JSON"), "ifc": gui.add_button("Download IFC"),
        "usd": gui.add_button("Download USDZ")}
    for kind, button in buttons.items():
        _bind(button, kind, build)


def _bind(button: viser.GuiButtonHandle, kind: ExportKind, build: Callable[[ExportKind], tuple[str, bytes]]
          ) -> None:
    @button.on_click
    def _(event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        try:
            filename, content = build(kind)
        except Exception as error:  # an IFC or USD writer's own error too: told, never silent
            event.client.add_notification("Nothing exported", failure(error), color="red",
                                          auto_close_seconds=4.0)
            return
        event.client.send_file_download(filename, content)
