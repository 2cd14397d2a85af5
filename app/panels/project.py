"""Project panel: the scans and their counts, per-scan visibility and the colouring of the preview."""

from __future__ import annotations

from typing import cast

import viser

from app.scene import ScanColouring, ScanHandle, scan_colours
from pipeline.project import Project


def populate_project(gui: viser.GuiApi, project: Project, total_preview: int) -> viser.GuiFolderHandle:
    """Create the panel; returns the folder so `bind_scans` can add per-scan toggles once scans are sent."""
    folder = gui.add_folder("Project")
    with folder:
        scans = project.record.scans
        points = sum(s.points for s in scans)
        offset = ", ".join(f"{x:,.3f}" for x in project.record.offset)
        gui.add_markdown(
            f"**{project.record.name}**  \n{len(scans)} scans, {points:,} points "
            f"({total_preview:,} shown)  \nworld offset: ({offset}) m"
        )
    return folder


def bind_scans(gui: viser.GuiApi, folder: viser.GuiFolderHandle, handles: list[ScanHandle]) -> None:
    with folder:
        colouring = gui.add_dropdown("Colour by", ("RGB", "per scan", "height"), initial_value="RGB")

        @colouring.on_update
        def _(_: viser.GuiEvent) -> None:
            for k, handle in enumerate(handles):
                handle.cloud.colors = scan_colours(handle, k, cast(ScanColouring, colouring.value))

        with gui.add_folder("Scans", expand_by_default=len(handles) <= 8):
            for handle in handles:
                scan = handle.scan
                label = f"{scan.name} ({scan.n_points:,})"
                toggle = gui.add_checkbox(label, initial_value=True,
                                          hint="; ".join(scan.warnings) or "shown in the 3-D view")
                _bind_visibility(toggle, handle)


def _bind_visibility(toggle: viser.GuiCheckboxHandle, handle: ScanHandle) -> None:
    @toggle.on_update
    def _(_: viser.GuiEvent) -> None:
        handle.cloud.visible = toggle.value
        if handle.station is not None:
            handle.station.visible = toggle.value
