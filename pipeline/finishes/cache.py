"""Finish maps in the project's wall cache, beside each wall's orthoimages:

    cache/walls/<key>/<id>_finish.png    uint16 region id per cell (0: no finish)
    cache/walls/<key>/<id>_finish.json   `CachedFinishes`: cell size, top edge, regions, the parameters used

A storey's floor map is kept the same way under `floor-<storey>` (`pipeline.finishes.floors.floor_map_id`), with

    cache/walls/<key>/floor-<storey>_seen.png   255 where the scans saw the floor, per floor image pixel

so that `asis evaluate` counts the pixels the floors benchmark counts without imaging the floors again.

Both written atomically (`pipeline.atomic`), the JSON last, so a reader never pairs a new label image with old
regions; a pair that does not read back consistently is None (computed again), never trusted.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pipeline import atomic
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES
from pipeline.finishes.record import FinishMap, FinishRegion
from pipeline.report import encode_png


class CachedFinishes(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    wall: str
    cell_size_m: float = Field(gt=0)
    top_m: float = Field(ge=0)
    shape: tuple[int, int]
    regions: list[FinishRegion]
    parameters: dict


def finish_paths(folder: Path, wall_id: str) -> tuple[Path, Path]:
    return folder / f"{wall_id}_finish.png", folder / f"{wall_id}_finish.json"


def save_finish_map(folder: Path, finish_map: FinishMap, parameters: dict) -> None:
    """One wall's finish map into the wall cache folder `folder`."""
    if int(finish_map.labels.max(initial=0)) > np.iinfo(np.uint16).max:
        raise ValueError(f"{finish_map.wall}: too many finish regions for a 16-bit label image")
    image_path, record_path = finish_paths(folder, finish_map.wall)
    atomic.write_bytes(image_path, encode_png(finish_map.labels.astype(np.uint16)))
    record = CachedFinishes(wall=finish_map.wall, cell_size_m=finish_map.cell_size_m, top_m=finish_map.top_m,
                            shape=finish_map.labels.shape, regions=list(finish_map.regions), parameters=parameters)
    atomic.write_text(record_path, record.model_dump_json(indent=1))


def load_finish_map(folder: Path, wall_id: str) -> FinishMap | None:
    """The cached finish map of a wall, or None when absent or inconsistent."""
    image_path, record_path = finish_paths(folder, wall_id)
    if not (image_path.is_file() and record_path.is_file()):
        return None
    try:
        record = CachedFinishes.model_validate_json(record_path.read_text())
    except (OSError, ValidationError):
        return None
    labels = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
    if labels is None or labels.dtype != np.uint16 or labels.shape != record.shape or record.wall != wall_id:
        return None
    ids = {region.id for region in record.regions}
    if not set(np.unique(labels).tolist()) <= ids | {0}:
        return None
    floor = any(region.finish in FLOOR_FINISHES for region in record.regions)
    return FinishMap(wall_id, record.cell_size_m, record.top_m, labels.astype(np.int32), tuple(record.regions),
                     FLOOR_FINISHES if floor else FINISHES)


def seen_path(folder: Path, map_id: str) -> Path:
    return folder / f"{map_id}_seen.png"


def save_seen(folder: Path, map_id: str, seen: np.ndarray) -> None:
    """A floor image's seen pixels ((H, W) bool) beside its finish map in the wall cache `folder`."""
    atomic.write_bytes(seen_path(folder, map_id), encode_png(np.where(seen, 255, 0).astype(np.uint8)))


def load_seen(folder: Path, map_id: str) -> np.ndarray | None:
    """(H, W) bool the floor image's seen pixels, or None when absent or unreadable."""
    path = seen_path(folder, map_id)
    if not path.is_file():
        return None
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint8 or image.ndim != 2:
        return None
    return image > 0
