"""Everything a browser can do to a project, without a browser: review decisions, ground-truth editing,
library and scan uploads, pipeline runs, exports and the evaluation — typed methods that return data or raise
AsisError (as nerfstudio's viewer hands its work to the pipeline, `app/server.py` only draws and routes).

Every value from the browser is checked here, at the edge: viser checks nothing a client sends (a dropdown
value, a number's min and max are hints to the browser), so types must be the library's, numbers finite and
in range, walls and elements existing, names bounded.
"""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal, assert_never

import numpy as np

from app.review import Review, ReviewError, reviewed_floors
from app.store import JOURNAL_FILE, Decision, ReviewStore, Target
from app.truth import from_detections, truth_elements, truth_file
from app.uploads import MAX_TRUTH_BYTES, inside_project, parse_truth, store_image_upload, store_scan_upload
from pipeline import atomic
from pipeline.bim.overlay import DesignOverlay, design_overlay, wall_residuals
from pipeline.classify.learned import LEARNED_FILE, Classifier, library_classifier, project_classifier
from pipeline.classify.reviews import ReviewedPlace, TooFewReviews, learn_from_reviews, reviewed_label
from pipeline.crop import Crop, wall_crop
from pipeline.distributed import Cluster, ClusterError, Connection
from pipeline.errors import AsisError
from pipeline.evaluate import MATCH_DISTANCE_M, Evaluation, TruthFile, confusion, evaluate, read_json_model
from pipeline.evaluate_freestanding import StandingEvaluation, evaluate_free_standing
from pipeline.evaluate_unknowns import UnknownEvaluation, evaluate_unknowns
from pipeline.evidence import Evidence, evidence
from pipeline.finishes import floors as floor_finishes
from pipeline.finishes.cache import load_finish_map, save_finish_map
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES
from pipeline.finishes.record import FinishMap, FinishRegion, FloorFinishes, WallFinishes
from pipeline.finishes.review import Correction, FloorCorrection, apply_corrections, correct_at, on_floor
from pipeline.geometry import WallFrame
from pipeline.io import Scan
from pipeline.library import (
    DEFAULT_LIBRARY,
    Library,
    Template,
    add_image,
    add_template,
    check_object_name,
    load_library,
)
from pipeline.library_crop import entry_from_crop
from pipeline.models import (
    UNKNOWN,
    Detection,
    DetectionsFile,
    DetectParams,
    FinishParams,
    LibraryEntry,
    UnknownParams,
)
from pipeline.progress import Progress
from pipeline.project import Project, add_scans, save_project
from pipeline.stages import project_stages
from pipeline.survey import project_walls
from pipeline.wallcache import cache_folder, cached_wall_set
from pipeline.wallimages import WallImage, WallSet

Verdict = Literal["confirm", "reject", "delete"]
History = Literal["undo", "redo"]
ExportKind = Literal["json", "ifc", "usd"]

MAX_NAME_CHARS = 64
SIZE_RANGE_M = (0.005, 3.0)
"""Element width and height; the library's sizes are within it."""
MOVE_MARGIN_M = 0.5
"""How far past its wall's rectangle an element may be moved or added."""
BOX_SIZE_RANGE_M = (0.02, 5.0)
"""A free-standing object's box sides (the detector keeps footprints up to 2.5 m, heights up to 2.2 m)."""


def check_reviewer(name: str) -> str:
    """The reviewer's name as stored with every decision: 1–64 printable characters."""
    name = name.strip()
    if not name:
        raise ReviewError("a reviewer name is needed for every decision")
    if len(name) > MAX_NAME_CHARS or not name.isprintable():
        raise ReviewError(f"a reviewer name is at most {MAX_NAME_CHARS} printable characters")
    return name


def check_number(label: str, value: object, low: float, high: float) -> float:
    """A number from the browser, finite and within [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise AsisError(f"{label}: {value!r} is not a number")
    if not low <= value <= high:
        raise AsisError(f"{label}: {value:g} is outside {low:g}…{high:g}")
    return float(value)


def _plain(value: object) -> object:
    """A numpy scalar (a handle's position) as the Python number it holds; anything else as it is."""
    return value.item() if isinstance(value, np.generic) else value


def download_stem(name: str) -> str:
    """A project name as the start of a download's file name: letters, digits, `-`, `_` and `.` only."""
    stem = re.sub(r"[^\w.-]+", "_", name, flags=re.ASCII).strip("._")[:MAX_NAME_CHARS]
    return stem or "project"


def reviewed_places(elements: list[Detection], proposed_types: dict[str, str]) -> list[ReviewedPlace]:
    """The elements a reviewer decided, as the pipeline learns from them (`proposed_types`: element id → the
    type the pipeline proposed, for telling a relabel; elements a reviewer added are absent from it). An unknown
    object confirmed as such teaches the library's types nothing and is left out."""
    places = []
    for element in elements:
        label = reviewed_label(element.status, element.type, proposed_types.get(element.id, element.type))
        # an unknown or a free-standing object teaches the wall classifier nothing
        if label is not None and label != UNKNOWN and element.wall is not None:
            places.append(ReviewedPlace(element.wall, element.u, element.v, label, element.type))
    return places


def _last_params(detections: Path) -> DetectParams:
    """The parameters of the last run (re-scoring keeps them), or the defaults."""
    if not detections.is_file():
        return DetectParams()
    extra = read_json_model(detections, DetectionsFile, "detections file").model_extra or {}
    return DetectParams.model_validate(extra.get("parameters") or {})


IMAGES_KEPT_BYTES = 2**30
"""The walls' images the session keeps in memory once read: all of a building's (423 MB for the 60 faces of one
house), so changing their rendering redraws at once; on a larger project, those last shown."""


def _images_of(wall_set: WallSet, wall_ids: set[str]) -> dict[str, WallImage]:
    """The images of the set's walls among `wall_ids` (a cached set reads them now; the others it does not)."""
    images = {wall_id: wall_set.image(wall_id) for wall_id in wall_ids}
    return {wall_id: image for wall_id, image in images.items() if image is not None}


def _upload(name: object, content: object) -> tuple[str, bytes]:
    """An upload's name and bytes as a browser sent them, checked for their types."""
    if not isinstance(name, str) or not isinstance(content, bytes):
        raise AsisError("the upload has no file name or no content")
    return name, content


def detect_params(canny_stop: object, min_rho_depth: object, min_rho_colour: object) -> DetectParams:
    """The Pipeline panel's three numbers as run parameters (the rest keep the paper's defaults)."""
    return DetectParams(canny_stop=check_number("Canny stop", canny_stop, 0.01, 1.0),
                        min_rho_depth=check_number("min ρ_D", min_rho_depth, 0.0, 1.0),
                        min_rho_colour=check_number("min ρ_C", min_rho_colour, 0.0, 1.0))


class ProjectSession:
    """One project opened for reviewing, shared by every browser (and testable without one)."""

    def __init__(self, project: Project, *, cluster: Cluster | None = None) -> None:
        """`cluster`: where pipeline runs detect, one task per wall (None: in this process)."""
        self.project = project
        self.cluster = cluster
        self._connection: Connection | None = None
        self._connecting = threading.Lock()
        self.store = ReviewStore(project.folder / JOURNAL_FILE)
        self.scans: list[Scan] = project.load_scans()
        self.review: Review | None = None
        self.truth_review: Review | None = None
        self.walls: dict[str, dict] = {}
        self.wall_set: WallSet | None = None
        self.floors: list[FloorFinishes] = []
        """Each storey's floor finish regions, as the last whole run classified them."""
        self.types: list[str] = []
        self.sizes: dict[str, tuple[float, float]] = {}
        self._lock = threading.RLock()
        """Held by every write to the project (scans, library, detections, truth, the reviews' rebasing):
        viser runs callbacks on a thread pool, so two uploads can arrive at once."""
        self._overlay: DesignOverlay | None = None
        self._templates: tuple[float, dict[str, Template]] | None = None
        """The library at the walls' pixel size, made on first use."""
        self._take_library()
        truth_path = project.folder / "truth.json"
        self.truth_at_start = (read_json_model(truth_path, TruthFile, "truth file")
                               if truth_path.is_file() else None)
        self._load_existing()

    def _load_existing(self) -> None:
        """Walls from the cache and proposals from detections.json, when a run was made before."""
        wall_set = cached_wall_set(self.project)
        if wall_set is not None:
            self._take_walls(wall_set)
        detections = self.project.folder / "detections.json"
        if detections.is_file():
            document = read_json_model(detections, DetectionsFile, "detections file")
            self.walls = {w["id"]: w for w in document.walls}
            self.floors = list(document.floors)
            self.review = Review(self.store, document.detections, document.walls)
        self._start_truth()

    def _take_walls(self, wall_set: WallSet) -> None:
        """The walls of a run; the reviews move to them at once, so a move or an add is checked and placed
        in the same frame (the ground truth is put on the new walls again)."""
        wall_set.keep(IMAGES_KEPT_BYTES)
        self.wall_set = wall_set
        self.walls = {record.id: record.contract() for record in wall_set.records()}
        walls = list(self.walls.values())
        if self.review is not None:
            self.review.rebase(self.review.proposals(), walls, keep_decided=False)
        if self.truth_review is not None and walls:
            self.truth_review.rebase(self._truth_base(walls), walls, keep_decided=False)

    def _truth_base(self, walls: list[dict]) -> list[Detection]:
        if self.truth_at_start is None:
            return []
        return truth_elements(self.truth_at_start, walls, self.sizes)

    def _start_truth(self) -> None:
        """The ground truth as a review of its own, once there are walls to put its objects on."""
        if self.truth_review is not None or not self.walls:
            return
        walls = list(self.walls.values())
        self.truth_review = Review(self.store, self._truth_base(walls), walls, target="truth")

    def _take_library(self) -> None:
        """The library's types and sizes, updated in place: the panels hold these very objects."""
        library = load_library(self.project.library_folder)
        self._templates = None
        self.types[:] = library.names
        self.sizes.clear()
        self.sizes.update({e.name: (e.size_mm[0] / 1000, e.size_mm[1] / 1000) for e in library.entries})

    # reading
    def design_overlay(self) -> DesignOverlay | None:
        """The design the project was aligned to, as outlines over the scans (None: not aligned); read once."""
        if self._overlay is None and self.project.record.alignment is not None:
            self._overlay = design_overlay(self.project, load_library(self.project.library_folder),
                                           list(self.walls.values()))
        return self._overlay

    def design_residuals(self) -> dict[str, float | None]:
        """Each wall's distance from the aligned design, mm, once `design_overlay` has read it (else empty);
        measured again when the walls changed (a run found others)."""
        overlay = self._overlay
        if overlay is None:
            return {}
        if set(overlay.residuals_mm) != set(self.walls):
            residuals, rms = wall_residuals(list(self.walls.values()), overlay.surfaces)
            self._overlay = overlay = dataclasses.replace(overlay, residuals_mm=residuals, rms_mm=rms)
        return overlay.residuals_mm

    def review_of(self, target: Target) -> Review | None:
        """The detections' review or the ground truth's; None before the first run."""
        match target:
            case "detection":
                return self.review
            case "truth":
                return self.truth_review
            case _:
                assert_never(target)

    def elements(self, target: Target = "detection") -> list[Detection]:
        review = self.review_of(target)
        return [] if review is None else review.elements()

    def refresh(self) -> tuple[int, ...]:
        """Take decisions written by another server or thread; the journal positions, to tell a change."""
        reviews = [r for r in (self.review, self.truth_review) if r is not None]
        for review in reviews:
            review.refresh()
        return tuple(r.last_seq for r in reviews)

    def truth_document(self) -> TruthFile | None:
        if self.truth_review is None:
            return self.truth_at_start
        elements = self.truth_review.elements()
        return truth_file(elements, list(self.walls.values())) if elements else None

    def evaluation(self) -> Evaluation | None:
        """Detections against the ground truth (proposed and confirmed count; rejected ones do not)."""
        truth = self.truth_document()
        if self.review is None or truth is None:
            return None
        return evaluate(DetectionsFile(walls=list(self.walls.values()), detections=self.review.elements()), truth)

    def object_evaluations(self) -> tuple[StandingEvaluation | None, UnknownEvaluation | None]:
        """Free-standing and unknown detections against the truth's boxes and unknown objects (proposed and
        confirmed count), each None when the truth has none of its kind."""
        truth = self.truth_document()
        if self.review is None or truth is None:
            return None, None
        detections = DetectionsFile(walls=list(self.walls.values()), detections=self.review.elements())
        standing = evaluate_free_standing(detections, truth) if any(o.box for o in truth.objects) else None
        unknowns = evaluate_unknowns(detections, truth) if any(o.type == UNKNOWN for o in truth.objects) else None
        return standing, unknowns

    def finish_map(self, wall_id: str) -> FinishMap | None:
        """The wall's finishes as the last `asis detect` classified them, with the reviewers' corrections
        (None: not classified)."""
        if wall_id not in self.walls:
            return None
        finish_map = load_finish_map(cache_folder(self.project), wall_id)
        if finish_map is None:
            return None
        return apply_corrections(finish_map, [c.correction for c in self.store.finish_corrections(wall_id)])

    def floor_maps(self) -> list[tuple[FloorFinishes, FinishMap]]:
        """Each storey's floor finish map as the last whole run classified them, with where it lies, both with
        the reviewers' corrections."""
        folder = cache_folder(self.project)
        corrections = [stored.correction for stored in self.store.floor_corrections()]
        maps = ((record, load_finish_map(folder, floor_finishes.floor_map_id(record.storey)))
                for record in self.floors)
        return [(apply_corrections(record, on_floor(record, corrections)),
                 apply_corrections(finish_map, on_floor(record, corrections)))
                for record, finish_map in maps if finish_map is not None]

    def correct_floor(self, reviewer: str, storey: object, x: object, y: object, finish: object) -> FinishRegion:
        """A reviewer's "the floor region here is `finish`" on a storey (world metres), stored in the journal
        at once; the region as it is now."""
        reviewer = check_reviewer(reviewer)
        floors = {record.storey: (record, finish_map) for record, finish_map in self.floor_maps()}
        if not isinstance(storey, str) or storey not in floors:
            raise AsisError(f"no floor finishes on storey {str(storey)[:MAX_NAME_CHARS]!r}"
                            + ("" if floors else ": run the pipeline on the whole building first"))
        if finish not in FLOOR_FINISHES:
            raise AsisError(f"floor finish: {str(finish)[:MAX_NAME_CHARS]!r} is not one of "
                            f"{', '.join(FLOOR_FINISHES)}")
        record, finish_map = floors[storey]
        x0, y0, _ = record.origin
        u0, v0, u1, v1 = finish_map.bounds_m
        correction = FloorCorrection(storey, check_number("x", x, x0 + u0, x0 + u1),
                                     check_number("y", y, y0 + v0, y0 + v1), finish)
        (local,) = on_floor(record, [correction])
        if finish_map.region_at(local.u_m, local.v_m) == 0:
            raise AsisError(f"{storey}: no floor finish region at x={correction.x_m:.2f} m, "
                            f"y={correction.y_m:.2f} m (the floor was not seen there)")
        corrected = correct_at(finish_map, *local)
        self.store.record_floor_finish(reviewer, correction)
        return corrected.region(corrected.region_at(local.u_m, local.v_m))

    def correct_finish(self, reviewer: str, wall_id: object, u: object, v: object, finish: object
                       ) -> FinishRegion:
        """A reviewer's "the region here is `finish`" on a wall (wall metres), stored in the journal at once;
        the region as it is now."""
        reviewer = check_reviewer(reviewer)
        wall = self.wall(wall_id)
        if finish not in FINISHES:
            raise AsisError(f"finish: {finish!r} is not one of {', '.join(FINISHES)}")
        correction = Correction(check_number("u", u, 0.0, wall["width"]), check_number("v", v, 0.0, wall["height"]),
                                finish)
        finish_map = self.finish_map(wall["id"])
        if finish_map is None:
            raise AsisError(f"wall {wall['id']} has no finishes classified: run the pipeline first")
        try:
            corrected = correct_at(finish_map, *correction)
        except ValueError as error:
            raise AsisError(str(error)) from None
        self.store.record_finish(reviewer, wall["id"], correction)
        return corrected.region(corrected.region_at(correction.u_m, correction.v_m))

    def finishes(self) -> list[WallFinishes]:
        """Every classified wall's finish regions as reviewed, in the form the exports take."""
        maps = ((wall, self.finish_map(wall_id)) for wall_id, wall in self.walls.items())
        return [m.record(wall["width"], wall["height"]) for wall, m in maps if m is not None]

    def confusion(self) -> dict[str, dict[str, int]] | None:
        """Truth type → detected type → count of the open and confirmed detections (None: no truth)."""
        truth = self.truth_document()
        if self.review is None or truth is None:
            return None
        return confusion(DetectionsFile(walls=list(self.walls.values()), detections=self.review.elements()), truth)

    def wall(self, wall_id: object) -> dict:
        """The wall a browser named; AsisError for any other value."""
        if not isinstance(wall_id, str) or wall_id not in self.walls:
            raise AsisError(f"no wall {str(wall_id)[:MAX_NAME_CHARS]!r}")
        return self.walls[wall_id]

    def crop(self, wall_id: str) -> Crop:
        """The wall's points at full resolution (local frame)."""
        return wall_crop(self.scans, self.wall(wall_id), self.project.offset)

    def evidence(self, target: Target, element: str) -> Evidence | None:
        """What the element is judged on: its scan crop and relief beside its type's and runner-up's templates
        (None: no such element, or its wall has no orthoimage in this session)."""
        review = self.review_of(target)
        found = None if review is None else next((d for d in review.elements() if d.id == element), None)
        image = None if found is None or found.wall is None or self.wall_set is None else self.wall_set.image(
            found.wall)
        if found is None or image is None:
            return None
        pixel_size_m = image.pixel_size_m
        if self._templates is None or self._templates[0] != pixel_size_m:
            library = load_library(self.project.library_folder)
            self._templates = (pixel_size_m, {t.name: t for t in library.templates(pixel_size_m)})
        return evidence(found, image, self._templates[1], pixel_size_m)

    # review decisions
    def _reviewing(self, target: Target) -> Review:
        review = self.review_of(target)
        if review is None:
            raise ReviewError("nothing to review yet: run the pipeline first")
        return review

    def _kind(self, kind: object) -> str:
        if not isinstance(kind, str) or kind not in self.types:
            raise ReviewError(f"{str(kind)[:MAX_NAME_CHARS]!r} is not a type of the project's library")
        return kind

    def _in_plane(self, wall: dict, u: object, v: object) -> tuple[float, float]:
        return (check_number("u (m)", u, -MOVE_MARGIN_M, wall["width"] + MOVE_MARGIN_M),
                check_number("v (m)", v, -MOVE_MARGIN_M, wall["height"] + MOVE_MARGIN_M))

    def decide(self, target: Target, reviewer: str, element: str, verdict: Verdict) -> Decision:
        review = self._reviewing(target)
        reviewer = check_reviewer(reviewer)
        match verdict:
            case "confirm":
                return review.confirm(reviewer, element)
            case "reject":
                return review.reject(reviewer, element)
            case "delete":
                return review.delete(reviewer, element)
            case _:
                assert_never(verdict)

    def relabel(self, target: Target, reviewer: str, element: str, kind: object) -> Decision:
        review = self._reviewing(target)
        return review.relabel(check_reviewer(reviewer), element, self._kind(kind))

    def resize(self, target: Target, reviewer: str, element: str, width_m: object, height_m: object
               ) -> Decision:
        review = self._reviewing(target)
        width = check_number("width (m)", width_m, *SIZE_RANGE_M)
        height = check_number("height (m)", height_m, *SIZE_RANGE_M)
        return review.resize(check_reviewer(reviewer), element, width, height)

    def move(self, target: Target, reviewer: str, element: str, u: object, v: object) -> Decision:
        """Move in the wall plane, to (u, v) metres from the wall's origin corner."""
        review = self._reviewing(target)
        current = review.get(element)
        u, v = self._in_plane(self.wall(current.wall), u, v)
        return review.move(check_reviewer(reviewer), element, u, v)

    def nudge(self, target: Target, reviewer: str, element: str, du: object, dv: object) -> Decision:
        """Move by (du, dv) metres in the wall plane (the panel's 1 cm buttons)."""
        current = self._reviewing(target).get(element)
        du = check_number("Δu (m)", du, -MOVE_MARGIN_M, MOVE_MARGIN_M)
        dv = check_number("Δv (m)", dv, -MOVE_MARGIN_M, MOVE_MARGIN_M)
        return self.move(target, reviewer, element, current.u + du, current.v + dv)

    def move_to_point(self, target: Target, reviewer: str, element: str, point: object) -> Decision:
        """Move to where a world point (the drag handle let go) falls in the element's wall plane."""
        current = self._reviewing(target).get(element)
        if not isinstance(point, list | tuple | np.ndarray) or np.shape(point) != (3,):
            raise AsisError(f"{str(point)[:MAX_NAME_CHARS]}: not a 3-D point")
        xyz = [check_number("position (m)", c.item() if isinstance(c, np.generic) else c, -1e7, 1e7)
               for c in point]
        u, v, _ = WallFrame.from_wall(self.wall(current.wall)).to_wall(np.asarray(xyz))
        return self.move(target, reviewer, element, float(u), float(v))

    def edit_box(self, target: Target, reviewer: str, element: str, centre: object, yaw_deg: object,
                 size_m: object) -> Decision:
        """Correct a free-standing object's box: `centre` (x, y) world metres in plan, within the walls' plan
        extent (plus `MOVE_MARGIN_M`), `yaw_deg` in −360…360 (kept in (−180, 180]), `size_m` its three sides
        within `BOX_SIZE_RANGE_M`; all checked here, they come from the browser."""
        review = self._reviewing(target)
        if not isinstance(centre, list | tuple | np.ndarray) or np.shape(centre) != (2,):
            raise AsisError(f"{str(centre)[:MAX_NAME_CHARS]}: not a point in plan (x, y)")
        if not isinstance(size_m, list | tuple | np.ndarray) or np.shape(size_m) != (3,):
            raise AsisError(f"{str(size_m)[:MAX_NAME_CHARS]}: not a box size (x, y, Z)")
        low, high = self._plan_extent()
        x, y = (check_number(f"{axis} (m)", _plain(c), lo - MOVE_MARGIN_M, hi + MOVE_MARGIN_M)
                for axis, c, lo, hi in zip("xy", centre, low, high, strict=True))
        width, depth, height = (check_number(f"box {axis} (m)", _plain(s), *BOX_SIZE_RANGE_M)
                                for axis, s in zip("xyz", size_m, strict=True))
        yaw = check_number("yaw (°)", _plain(yaw_deg), -360.0, 360.0)
        yaw = 180.0 - (180.0 - yaw) % 360.0
        return review.edit_box(check_reviewer(reviewer), element, x, y, yaw, (width, depth, height))

    def _plan_extent(self) -> tuple[np.ndarray, np.ndarray]:
        """(2,) low and high corners of the walls in plan, world metres (where a box may be moved to)."""
        ends = [np.asarray(w["origin"], float)[:2] + np.asarray(w["u"], float)[:2] * t * w["width"]
                for w in self.walls.values() for t in (0.0, 1.0)]
        if not ends:
            raise ReviewError("the project has no walls yet: run the pipeline first")
        return np.min(ends, axis=0), np.max(ends, axis=0)

    def undo_possible(self, target: Target, reviewer: str) -> tuple[bool, bool]:
        """Whether `reviewer` has something to undo and to redo (the buttons are enabled accordingly)."""
        review = self.review_of(target)
        if review is None or not reviewer:
            return False, False
        return review.next_undo(reviewer) is not None, review.next_redo(reviewer) is not None

    def add(self, target: Target, reviewer: str, kind: object, wall_id: object, u: object, v: object
            ) -> Decision:
        """A missing element of a library type at (u, v) on a wall, in its library size."""
        review = self._reviewing(target)
        kind = self._kind(kind)
        wall = self.wall(wall_id)
        u, v = self._in_plane(wall, u, v)
        return review.add(check_reviewer(reviewer), kind, wall["id"], u, v, *self.sizes[kind])

    def history(self, target: Target, reviewer: str, action: History) -> Decision:
        review = self._reviewing(target)
        reviewer = check_reviewer(reviewer)
        match action:
            case "undo":
                return review.undo(reviewer)
            case "redo":
                return review.redo(reviewer)
            case _:
                assert_never(action)

    # ground truth
    def _truth(self) -> Review:
        if self.truth_review is None:
            raise AsisError("the project has no walls yet: run the pipeline first")
        return self.truth_review

    def truth_from_confirmed(self, reviewer: str) -> str:
        """Add the confirmed detections no truth object stands for yet."""
        with self._lock:
            truth = self._truth()
            new = from_detections(self.elements(), truth.elements(), self.walls, MATCH_DISTANCE_M)
            truth.put_all(check_reviewer(reviewer), "add", new)
            return f"{len(new)} confirmed detections added; the truth holds {len(truth.elements())} objects"

    def open_truth(self, reviewer: str, name: str, document: TruthFile) -> str:
        """Replace the ground truth by a truth file's objects."""
        with self._lock:
            truth = self._truth()
            elements = truth_elements(document, list(self.walls.values()), self.sizes)
            truth.put_all(check_reviewer(reviewer), "load", elements, replace=True)
            return f"{name}: {len(elements)} truth objects"

    def open_truth_path(self, reviewer: str, typed: object) -> str:
        """A truth file inside the project folder, its size checked before it is read."""
        if not isinstance(typed, str):
            raise AsisError("the truth file must be given as a path")
        path = inside_project(self.project.folder, typed)
        if not path.is_file():
            raise AsisError(f"{typed[:200]}: no such file in the project folder")
        document = read_json_model(path, TruthFile, "truth file", max_bytes=MAX_TRUTH_BYTES)
        return self.open_truth(reviewer, path.name, document)

    def open_truth_upload(self, reviewer: str, name: object, content: object) -> str:
        name, content = _upload(name, content)
        return self.open_truth(reviewer, name, parse_truth(name, content))

    def save_truth(self) -> str:
        with self._lock:
            document = truth_file(self._truth().elements(), list(self.walls.values()))
            atomic.write_text(self.project.folder / "truth.json", document.model_dump_json(indent=1) + "\n")
            return f"truth.json: {len(document.objects)} objects"

    # pipeline runs
    def run_pipeline(self, params: DetectParams, progress: Progress, wall: str | None = None, *,
                     on_walls: Callable[[], object] | None = None) -> str:
        """Walls (from the cache when current), then detection on every wall or on `wall` only (the other
        walls keep their proposals); `on_walls` is called once the walls are known, before detection."""
        if wall is not None:
            self.wall(wall)
        connection = self._connected()
        try:
            with self._lock:  # the wall cache follows the scans: no scan is added meanwhile
                wall_set, _ = project_walls(self.project, progress, cluster=connection)
                cache = cache_folder(self.project)  # where the cluster's tasks read the walls just computed
                self._take_walls(wall_set)
        except ClusterError:
            self._disconnect()
            raise
        if on_walls is not None:
            on_walls()
        library = load_library(self.project.library_folder)
        classifier = None  # the library's, read or trained by `detect`
        if (self.project.folder / LEARNED_FILE).is_file():
            classifier, _ = project_classifier(self.project.folder, library, wall_set.pixel_size_m)
        return self._detect(wall_set, library, params, progress, wall, connection, cache, classifier)

    def _detect(self, wall_set: WallSet, library: Library, params: DetectParams, progress: Progress,
                wall: str | None, connection: Connection | None, cache: Path, classifier: Classifier | None,
                *, floors: bool = True) -> str:
        """Detection on every wall (or `wall`), written to detections.json; the review takes the proposals
        (decided elements keep their decisions). With `floors`, a run on every wall classifies each storey's floor
        finishes too; otherwise the floors stay as they were."""
        try:  # as `asis detect`: on a cluster the stages side by side, the workers busy to the end
            run, floor_found = project_stages(self.project, wall_set, library, params=params,
                                              walls=None if wall is None else [wall], cache=cache,
                                              classifier=classifier, finishes=FinishParams(),
                                              unknowns=UnknownParams(), floors=floors, cluster=connection,
                                              progress=progress)
        except ClusterError:
            self._disconnect()  # a scheduler that went away: the next run connects afresh
            raise
        with self._lock:
            proposals = list(run.detections)
            if wall is not None and self.review is not None:
                proposals += [d for d in self.review.proposals() if d.wall != wall]
            if floor_found is not None:
                self.floors = floor_found.records
            document = run.document(params, library).model_copy(update={
                "walls": list(self.walls.values()), "detections": proposals, "floors": self.floors})
            atomic.write_text(self.project.folder / "detections.json",
                              document.model_dump_json(indent=1) + "\n")
            for finish_map in run.finishes.values():
                save_finish_map(cache, finish_map, FinishParams().model_dump())
            if self.review is None:
                self.review = Review(self.store, proposals, document.walls)
            else:
                self.review.rebase(proposals, document.walls)
            self._start_truth()
        return f"{len(run.detections)} proposals on {len(run.walls)} walls"

    def learn_from_reviews(self, progress: Progress) -> str:
        """Refit the type classifier on this project's reviewed detections (confirmed, relabelled, rejected),
        keep it in the project, and re-score the open proposals with it; what was learned, in one line.
        With too few reviews the library-trained classifier is kept (a learned one of older reviews is
        removed) and the message says so."""
        review = self._reviewing("detection")
        places = reviewed_places(review.elements(), {d.id: d.type for d in review.proposals()})
        connection = self._connected()
        with self._lock:
            wall_set, _ = project_walls(self.project, progress, cluster=connection)
            cache = cache_folder(self.project)
            self._take_walls(wall_set)
        library = load_library(self.project.library_folder)
        pixel_size_m = wall_set.pixel_size_m
        library_trained, _ = library_classifier(library, pixel_size_m)
        started = time.perf_counter()
        try:
            learned = learn_from_reviews(library_trained, places, _images_of(wall_set, {p.wall for p in places}),
                                         library.templates(pixel_size_m), pixel_size_m=pixel_size_m)
        except TooFewReviews as few:
            (self.project.folder / LEARNED_FILE).unlink(missing_ok=True)
            return str(few)
        learned.save(self.project.folder / LEARNED_FILE)
        seconds = time.perf_counter() - started
        before = {d.id: d.type for d in review.elements() if d.status == "proposed"}
        params = _last_params(self.project.folder / "detections.json")
        self._detect(wall_set, library, params, progress, None, connection, cache, learned,
                     floors=False)  # re-scoring: the floors do not depend on the type classifier
        after = [d for d in review.elements() if d.status == "proposed"]
        retyped = sum(d.id not in before for d in after)  # a detection's id names its type
        kinds = {kind: sum(p.label == kind for p in places) for kind in {p.label for p in places}}
        taught = ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items()))
        return (f"learned from {len(places)} reviewed detections ({taught}) in {seconds:.1f} s; "
                f"{len(after)} open proposals re-scored, {retyped} of them new or of another type")

    def _connected(self) -> Connection | None:
        """The cluster, connected at the first run and kept: a local cluster takes seconds to start."""
        if self.cluster is None:
            return None
        with self._connecting:
            if self._connection is None:
                self._connection = Connection(self.cluster)
            return self._connection

    def _disconnect(self) -> None:
        with self._connecting:
            if self._connection is not None:
                self._connection.close()
                self._connection = None

    # uploads
    def add_scan_upload(self, name: object, content: object) -> list[Scan]:
        """Validate an uploaded scan like `asis init` does and add it to the project; on any failure the
        uploaded file is removed again (a retry is not refused as a duplicate)."""
        name, content = _upload(name, content)
        with self._lock:  # two uploads at once would both take the next scan number
            path = store_scan_upload(self.project.folder, name, content)
            try:
                added = add_scans(self.project, [path])
            except BaseException:
                path.unlink(missing_ok=True)
                raise
            self.scans += added
            return added

    def add_library_image(self, name: object, size_mm: object, file_name: object, content: object) -> str:
        """A sign image as a library object, like `asis library add-image`. A project on the bundled library
        gets its own copy (the bundled one is never written): the image is added to a staged copy first, and
        the project switches to it only once that worked, so a refused image leaves the project as it was.
        The upload is removed whatever the outcome (the library keeps its own resampled copy)."""
        if not isinstance(name, str):
            raise AsisError("the object name must be text")
        name = check_object_name(name.strip())
        if not isinstance(size_mm, list | tuple) or len(size_mm) != 2:
            raise AsisError(f"size (mm): {str(size_mm)[:MAX_NAME_CHARS]} is not a width and a height")
        size = (check_number("width (mm)", size_mm[0], 5.0, 3000.0),
                check_number("height (mm)", size_mm[1], 5.0, 3000.0))
        file_name, content = _upload(file_name, content)
        with self._lock:  # library.json is read, extended and written
            image = store_image_upload(self.project.folder, file_name, content)
            try:
                library = self.project.library_folder
                if library is None:
                    entry = self._add_to_copied_library(lambda folder: add_image(folder, name, image, size))
                else:
                    entry = add_image(library, name, image, size)
            finally:
                image.unlink(missing_ok=True)
            self._take_library()
        return f"{entry.name}: {entry.size_mm[0]:g} × {entry.size_mm[1]:g} mm; the next run looks for it"

    def learn_unknown(self, reviewer: str, element: object, name: object) -> str:
        """An unknown object made a library object in one click: its colour and depth templates cropped from
        its wall's orthoimages, its size from its measured box (`pipeline.library_crop`), written into the
        project's library (a copy of the bundled one on first use, as `add_library_image`); the element is
        relabelled as the new type and confirmed, so the next run finds the others like it."""
        reviewer = check_reviewer(reviewer)
        if not isinstance(name, str):
            raise AsisError("the object name must be text")
        name = check_object_name(name.strip())
        review = self._reviewing("detection")
        if not isinstance(element, str):
            raise ReviewError("choose an element first")
        found = review.get(element)
        if found.type != UNKNOWN:
            raise ReviewError(f"{found.id} is a {found.type}, not an unknown object: relabel it instead")
        if name in self.types:
            raise ReviewError(f"{name!r} is a type of the library already: relabel the element as it")
        image = None if self.wall_set is None or found.wall is None else self.wall_set.image(found.wall)
        if image is None:
            raise ReviewError(f"wall {found.wall} has no orthoimage in this session: run the pipeline first")
        entry, colour, depth = entry_from_crop(image, found, name)
        with self._lock:  # library.json is read, extended and written
            library = self.project.library_folder
            if library is None:
                self._add_to_copied_library(lambda folder: add_template(folder, entry, colour, depth))
            else:
                add_template(library, entry, colour, depth)
            self._take_library()
        review.relabel(reviewer, found.id, name)
        review.confirm(reviewer, found.id)
        return (f"{name}: {entry.size_mm[0]:.0f} × {entry.size_mm[1]:.0f} × {entry.size_mm[2]:.0f} mm from "
                f"{found.id}; the next run looks for it")

    def _add_to_copied_library(self, add: Callable[[Path], LibraryEntry]) -> LibraryEntry:
        """The bundled library copied to `library/` with the object `add(folder)` adds, then used by the
        project."""
        target = self.project.folder / "library"
        if target.exists() or target.is_symlink():
            raise AsisError(f"{target}: exists but the project does not use it (project.json names no library);"
                            " move it away, or name it in project.json")
        staged = Path(tempfile.mkdtemp(dir=self.project.folder, prefix=".library-"))
        try:
            shutil.copytree(DEFAULT_LIBRARY, staged, dirs_exist_ok=True)
            entry = add(staged)  # validates the object: nothing else changed yet
            staged.rename(target)
        except BaseException:
            shutil.rmtree(staged, ignore_errors=True)
            raise
        before = self.project.record
        self.project.record = before.model_copy(update={"library": "library"})
        try:
            save_project(self.project)
        except BaseException:
            self.project.record = before
            shutil.rmtree(target, ignore_errors=True)
            raise
        return entry

    # export
    def export(self, kind: ExportKind) -> tuple[str, bytes]:
        """The confirmed elements as (file name, content): JSON, IFC or USDZ. The project's name (free text)
        appears only in the download's name, sanitised, never in a path of this machine."""
        if self.review is None:
            raise AsisError("nothing to export yet: run the pipeline and confirm detections")
        confirmed = [d for d in self.review.elements() if d.status == "confirmed"]
        walls = list(self.walls.values())
        name = self.project.record.name
        download = f"{download_stem(name)}-confirmed"
        finishes, floors = self.finishes(), reviewed_floors(self.floors, self.store)
        if kind == "json":
            document = DetectionsFile(walls=walls, detections=confirmed, finishes=finishes, floors=floors)
            return f"{download}.json", document.model_dump_json(indent=1).encode()
        from pipeline.bim.ifc import build_ifc, write_ifc  # IfcOpenShell and USD load in ~0.6 s: on first use
        from pipeline.bim.usd import write_usd

        with tempfile.TemporaryDirectory() as folder:
            library = load_library(self.project.library_folder)
            match kind:
                case "ifc":
                    path = Path(folder) / "export.ifc"
                    write_ifc(path, build_ifc(walls, confirmed, library, project_name=name, finishes=finishes,
                                              floors=floors))
                case "usd":
                    path = Path(folder) / "export.usdz"
                    write_usd(path, walls, confirmed, library, project_name=name, finishes=finishes,
                              floors=floors)
                case _:
                    assert_never(kind)
            return f"{download}{path.suffix}", path.read_bytes()

    def close(self) -> None:
        self._disconnect()
        self.store.close()
