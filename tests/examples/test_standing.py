"""The examples' free-standing objects: several kinds, some turned, inside their room on its floor, with truth
boxes."""

from __future__ import annotations

import numpy as np
import pytest

from examples.building.house import make_house
from examples.building.layout import make_layout
from examples.building.standing import PLACED_MODELS, footprint
from examples.building.write import truth_objects
from pipeline.evaluate import TruthFile
from pipeline.models import UNKNOWN


def _turned(yaw_deg: float) -> bool:
    return abs((yaw_deg + 45.0) % 90.0 - 45.0) > 5.0


@pytest.mark.parametrize("seed", [0, 3])
def test_the_corridor_has_several_kinds_inside_it(seed: int) -> None:
    layout = make_layout(seed)
    kinds = {thing.name for thing in layout.standing}
    assert "cabinet" in kinds and len(kinds) >= 3
    for thing in layout.standing:
        corners = footprint(thing)
        assert corners.min() >= -1e-6 and corners[:, 0].max() <= layout.length + 1e-6
        assert corners[:, 1].max() <= layout.width + 1e-6
    truth = TruthFile.model_validate(truth_objects(layout, np.zeros(3)))
    boxes = [o for o in truth.objects if o.box is not None]
    assert len(boxes) == len(layout.standing) and all(o.wall is None for o in boxes)
    components = [o for o in truth.on_walls() if o.type != UNKNOWN]  # unknown objects hang on walls too
    assert len(components) == len([i for i in layout.items if i.model.in_library])


@pytest.mark.parametrize("seed", [0, 2])
def test_the_building_has_every_kind_some_turned_each_in_its_room(seed: int) -> None:
    house = make_house(seed)
    kinds = {thing.name for thing in house.standing}
    assert {m.name for m in PLACED_MODELS} | {"cabinet", "shelf", "desk"} <= kinds
    placed = [t for t in house.standing if t.name in {m.name for m in PLACED_MODELS}]
    assert any(_turned(t.yaw_deg) for t in placed if not t.round)
    for thing in house.standing:
        room = house.plan.room(thing.room)
        corners = footprint(thing)
        assert corners[:, 0].min() >= room.x0 - 1e-6 and corners[:, 0].max() <= room.x1 + 1e-6
        assert corners[:, 1].min() >= room.y0 - 1e-6 and corners[:, 1].max() <= room.y1 + 1e-6
        floor = house.plan.storey(room.storey).floor_z
        assert thing.center[2] - thing.size[2] / 2 == pytest.approx(floor)
