"""Project panel (shared by every browser): the scans and their counts, per-scan visibility, the colouring of
the preview, how the walls' orthoimages are shown, and adding a scan by upload."""

from __future__ import annotations

from collections.abc import Callable
from typing import cast, get_args

import viser

from app.markup import text
from app.scene import ScanColouring, ScanHandle, scan_colours
from app.session import tell_outcome
from app.uploads import MAX_IMAGE_BYTES, MAX_SCAN_BYTES
from pipeline.project import Project

WALL_IMAGES = ("normalised colour", "colour as scanned", "depth", "hidden")


class ProjectPanel:
    def __init__(self, gui: viser.GuiApi, project: Project, total_preview: int,
                 upload_scan: Callable[[object, object], str], show_walls: Callable[[str], list[str]],
                 upload_image: Callable[[object, object, object, object], str]) -> None:
        """`upload_scan(name, content)` adds a scan and says what it added; `show_walls(mode)` redraws walls and
        says which it could not draw; `upload_image(object name, size mm, file name, content)` adds a library
        object."""
        self._gui, self._project = gui, project
        self.handles: list[ScanHandle] = []
        self.text = gui.add_markdown("")
        self.colouring = gui.add_dropdown("Colour by", ("RGB", "per scan", "height"), initial_value="RGB")
        self.wall_image = gui.add_dropdown("Wall images", WALL_IMAGES, initial_value=WALL_IMAGES[0],
                                           hint="orthoimage textures: depth in turbo, −30 (blue) to +60 mm")
        upload = gui.add_upload_button("Add a scan (upload)", hint=f"PLY, PCD, E57, LAS/LAZ, XYZ/PTS up to "
                                                                   f"{MAX_SCAN_BYTES // 2**20} MB")
        self.scans_folder = gui.add_folder("Scans")
        with gui.add_folder("Library", expand_by_default=False):
            object_name = gui.add_text("Object name", "", hint="e.g. first_aid_sign")
            size = gui.add_vector2("Size (mm)", (200.0, 200.0), min=(5.0, 5.0), max=(3000.0, 3000.0), step=1.0)
            image = gui.add_upload_button("Add a sign image (upload)", mime_type="image/*",
                                          hint=f"PNG, JPEG or SVG up to {MAX_IMAGE_BYTES // 2**20} MB: the "
                                               "object's front, matched in colour")
        self.design = gui.add_folder("Design", visible=False)
        self._describe(total_preview)
        self.colouring.on_update(lambda _: self._recolour())

        @self.wall_image.on_update
        def _(event: viser.GuiEvent) -> None:
            unread = show_walls(self.wall_image.value)
            if unread and event.client is not None:
                event.client.add_notification(f"{len(unread)} wall(s) not drawn", "; ".join(unread)[:400],
                                              color="red", auto_close_seconds=8.0)

        @upload.on_upload
        def _(event: viser.GuiEvent) -> None:
            def add() -> str:
                file = upload.value
                return upload_scan(file.name, file.content)

            if tell_outcome(event.client, add, "Scan added",
                            "Scan not added", seconds=6.0):
                self._describe(sum(h.shown for h in self.handles))

        @image.on_upload
        def _(event: viser.GuiEvent) -> None:
            def add_image() -> str:  # the session checks every value: a client can send anything
                file = image.value
                return upload_image(object_name.value, size.value, file.name, file.content)

            tell_outcome(event.client, add_image, "Library object added", "Library object not added", seconds=6.0)

    def _describe(self, shown: int) -> None:
        scans = self._project.record.scans
        points = sum(s.points for s in scans)
        offset = ", ".join(f"{x:,.3f}" for x in self._project.record.offset)
        self.text.content = (f"**{text(self._project.record.name)}**  \n{len(scans)} scans, {points:,} points "
                             f"({shown:,} shown)  \nworld offset: ({offset}) m")

    def show_design(self, designs: list[str], rms_mm: float | None, components: int,
                    shown: Callable[[bool], None]) -> None:
        """The design the project is aligned to, with a toggle for its outlines over the scans."""
        self.design.visible = True
        with self.design:
            residual = "" if rms_mm is None else f", walls {rms_mm:.1f} mm RMS from it"
            marked = f", its {components} components orange crosses" if components else ""
            self._gui.add_markdown(f"Design: {text(' + '.join(designs))} (aligned{residual}): wall faces blue"
                                   f"{marked}")
            toggle = self._gui.add_checkbox("Show the design", initial_value=True,
                                            hint="the design's wall faces and components over the scans")
        toggle.on_update(lambda _: shown(bool(toggle.value)))

    def design_not_drawn(self, reason: str) -> None:
        self.design.visible = True
        with self.design:
            self._gui.add_markdown(f"Design not drawn: {text(reason)}")

    def bind_scans(self, handles: list[ScanHandle]) -> None:
        """A visibility toggle per scan (the colouring applies to every scan)."""
        for handle in handles:
            self.handles.append(handle)
            scan = handle.scan
            with self.scans_folder:
                toggle = self._gui.add_checkbox(f"{scan.name} ({scan.n_points:,})", initial_value=True,
                                                hint="; ".join(scan.warnings) or "shown in the 3-D view")
            _bind_visibility(toggle, handle)
        if self.colouring.value != "RGB":
            self._recolour()

    def _recolour(self) -> None:
        if self.colouring.value not in get_args(ScanColouring):  # viser does not check a dropdown's value
            return
        colouring = cast(ScanColouring, self.colouring.value)
        for k, handle in enumerate(self.handles):
            handle.set_colours(*scan_colours(handle, k, colouring))


def _bind_visibility(toggle: viser.GuiCheckboxHandle, handle: ScanHandle) -> None:
    toggle.on_update(lambda _: handle.set_visible(bool(toggle.value)))  # a client can send any value
