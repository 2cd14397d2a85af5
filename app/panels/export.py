"""Export panel: the confirmed elements downloaded to this browser as JSON, IFC or USDZ."""

from __future__ import annotations

from collections.abc import Callable

import viser

from app.panels import ORDER
from pipeline.errors import AsisError


def populate_export(gui: viser.GuiApi, build: Callable[[str], tuple[str, bytes]]) -> None:
    with gui.add_folder("Export", order=ORDER["Export"]):
        buttons = {kind: gui.add_button(label) for kind, label in
                   (("json", "Download JSON"), ("ifc", "Download IFC"), ("usd", "Download USDZ"))}
    for kind, button in buttons.items():
        _bind(button, kind, build)


def _bind(button: viser.GuiButtonHandle, kind: str, build: Callable[[str], tuple[str, bytes]]) -> None:
    @button.on_click
    def _(event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        try:
            filename, content = build(kind)
        except AsisError as error:
            event.client.add_notification("Nothing exported", str(error), color="red", auto_close_seconds=4.0)
            return
        event.client.send_file_download(filename, content)
