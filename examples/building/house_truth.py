"""The truth of a generated building: its components (`truth.json`, DESIGN.md §4.5, with storey and room) and
its storeys, rooms, faces and walls (`walls_truth.json`, `pipeline.models.BuildingTruth`), and a plan image.
"""

from __future__ import annotations

import cv2
import numpy as np

from examples.building.house import House
from pipeline.models import (
    BuildingTruth,
    TruthFace,
    TruthFinish,
    TruthFinishRegion,
    TruthFloorRegion,
    TruthOpening,
    TruthRoom,
    TruthStair,
    TruthStorey,
    TruthWallBody,
)

WALLS_TRUTH_FILE = "walls_truth.json"
PLAN_PX_PER_M = 60


def house_truth_objects(house: House, shift: np.ndarray) -> dict:
    """Every library component, centred on its face's plane, with the face, storey and room it is on; then the
    protruding distractors as `unknown` objects."""
    objects = []
    items = [i for i in house.items if i.model.in_library] + [i for i in house.items if i.model.unknown]
    for k, item in enumerate(items):
        face = house.wall(item.wall)
        objects.append(item.truth(k + 1, face, shift) | {"storey": face.storey, "room": face.room})
    return {"objects": objects + [thing.truth(k + 1, shift) for k, thing in enumerate(house.standing)]}


def building_truth(house: House, shift: np.ndarray) -> BuildingTruth:
    """Storeys, rooms, faces (openings and tile bands in face metres) and walls, world metres moved by `shift`."""
    plan = house.plan
    tiled = {plan.face(t[0]).room for t in house.tiles}
    storeys = [TruthStorey(id=s.id, name=s.name, floor_z=s.floor_z + shift[2], ceiling_z=s.ceiling_z + shift[2])
               for s in plan.storeys]
    rooms = [TruthRoom(id=r.id, storey=r.storey, name=r.name, kind=r.kind,
                       polygon=[(x + shift[0], y + shift[1]) for x, y in r.polygon],
                       finish=TruthFinish(paint=_rgb(r.paint), tiled=r.id in tiled),
                       floor=_floor_truth(house, r.id, shift)) for r in plan.rooms]
    faces = []
    for face in plan.faces:
        openings = [TruthOpening(kind="door" if o.kind == "door" else "window", u0=o.u0, v0=o.v0, u1=o.u1, v1=o.v1,
                                 open=o.kind == "door" and not o.leaf) for o in plan.openings[face.id]]
        faces.append(TruthFace(
            id=face.id, wall=face.wall, storey=face.storey, room=face.room, origin=_point(face.origin + shift),
            u=_point(face.u), v=_point(face.v), normal=_point(face.normal), width=face.width, height=face.height,
            thickness=face.thickness, openings=openings,
            tiles=[(u0, v0, u1, v1) for f, u0, v0, u1, v1 in house.tiles if f == face.id],
            finishes=[TruthFinishRegion(finish=r.finish, u0=r.rect[0], v0=r.rect[1], u1=r.rect[2], v1=r.rect[3])
                      for r in house.finishes if r.face == face.id],
            covered=_covered(house, face.id)))
    walls = [TruthWallBody(id=w.id, storey=w.storey, faces=[f.id for f in plan.faces if f.wall == w.id],
                           thickness=w.thickness, outer=w.outer) for w in plan.walls]
    x0, y0, x1, y1 = plan.stair.void
    void = [(x + shift[0], y + shift[1]) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    stair = TruthStair(rooms=plan.stair.room_ids, void=void, risers=plan.stair.risers, riser=plan.stair.riser,
                       going=plan.stair.going)
    return BuildingTruth(storeys=storeys, rooms=rooms, faces=faces, walls=[w for w in walls if w.faces],
                         stairs=[stair])


def _floor_truth(house: House, room_id: str, shift: np.ndarray) -> list[TruthFloorRegion]:
    """The room's floor finish regions in painting order, world metres moved by `shift`."""
    return [TruthFloorRegion(finish=r.finish, x0=r.rect[0] + shift[0], y0=r.rect[1] + shift[1],
                             x1=r.rect[2] + shift[0], y1=r.rect[3] + shift[1])
            for r in house.floors if r.room == room_id]


def _covered(house: House, face_id: str) -> list[tuple[float, float, float, float]]:
    """The footprint of everything hung on the face (components and distractors), face metres."""
    rects = []
    for item in (i for i in house.items if i.wall == face_id):
        half_w, half_h = item.model.size_mm[0] / 2000, item.model.size_mm[1] / 2000
        rects.append((item.u - half_w, item.v - half_h, item.u + half_w, item.v + half_h))
    return rects


def render_plan(house: House) -> np.ndarray:
    """A top-down BGR image of each storey side by side: rooms in their paint, walls dark grey, windows pale blue,
    doors (open: a gap, closed: a brown leaf) and open leaves, furniture grey, the flight's treads, stations red."""
    plan = house.plan
    margin = 0.6
    scale = PLAN_PX_PER_M
    panel_w = int((plan.length + 2 * margin) * scale)
    height = int((plan.depth + 2 * margin) * scale)
    image = np.full((height, panel_w * len(plan.storeys), 3), 255, np.uint8)

    def px(x: float, y: float, panel: int) -> tuple[int, int]:
        return int(round((x + margin) * scale)) + panel * panel_w, int(round((plan.depth + margin - y) * scale))

    for panel, storey in enumerate(plan.storeys):
        lo, hi = px(-plan.outer_thickness, -plan.outer_thickness, panel), px(
            plan.length + plan.outer_thickness, plan.depth + plan.outer_thickness, panel)
        cv2.rectangle(image, lo, hi, (70, 70, 70), -1)
        for room in (r for r in plan.rooms if r.storey == storey.id):
            r, g, b = _rgb(room.paint)
            cv2.rectangle(image, px(room.x0, room.y0, panel), px(room.x1, room.y1, panel), (b, g, r), -1)
        for face in (f for f in plan.faces if f.storey == storey.id):
            for window in (o for o in plan.openings[face.id] if o.kind == "window"):
                near = face.to_world(np.array(window.u0), np.array(0.0))
                far = face.to_world(np.array(window.u1), np.array(0.0), -face.thickness)
                cv2.rectangle(image, px(near[0], near[1], panel), px(far[0], far[1], panel), (235, 200, 150), -1)
        for door in (d for d in plan.doors if d.storey == storey.id):
            wall = plan.wall(door.wall)
            half = wall.thickness / 2
            x0, y0, x1, y1 = ((door.a0, wall.centre - half, door.a1, wall.centre + half) if wall.axis == "x"
                              else (wall.centre - half, door.a0, wall.centre + half, door.a1))
            colour = (235, 235, 235) if door.open else (62, 102, 150)
            cv2.rectangle(image, px(x0, y0, panel), px(x1, y1, panel), colour, -1)
        for leaf, room_id in plan.open_leaves:
            if plan.room(room_id).storey == storey.id:
                cv2.rectangle(image, px(leaf[0][0], leaf[0][1], panel), px(leaf[1][0], leaf[1][1], panel),
                              (62, 102, 150), -1)
        for piece in (f for f in house.furniture if plan.room(f.room).storey == storey.id):
            cv2.rectangle(image, px(piece.box[0][0], piece.box[0][1], panel),
                          px(piece.box[1][0], piece.box[1][1], panel), (110, 110, 110), -1)
        x0, y0, x1, y1 = plan.stair.void
        cv2.rectangle(image, px(x0, y0, panel), px(x1, y1, panel), (60, 60, 60), 1)
        for low, high in plan.stair.steps:
            cv2.line(image, px(low[0], low[1], panel), px(low[0], high[1], panel), (60, 60, 60), 1)
        for room in (r for r in plan.rooms if r.storey == storey.id):
            cv2.putText(image, room.name, px(room.x0 + 0.15, room.y1 - 0.35, panel), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4, (40, 40, 40), 1, cv2.LINE_AA)
        label = px(0.0, plan.depth + plan.outer_thickness + 0.1, panel)
        cv2.putText(image, storey.name, label, cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    for station, room_id in zip(house.stations, house.station_rooms):
        panel = plan.storeys.index(plan.storey(plan.room(room_id).storey))
        cv2.circle(image, px(station[0], station[1], panel), 5, (0, 0, 220), -1, cv2.LINE_AA)
    return image


def _rgb(colour: tuple[float, float, float]) -> tuple[int, int, int]:
    return int(round(colour[0])), int(round(colour[1])), int(round(colour[2]))


def _point(vector: np.ndarray) -> tuple[float, float, float]:
    return float(vector[0]), float(vector[1]), float(vector[2])
