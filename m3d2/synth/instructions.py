"""What a generated house's tasks are written from (:class:`HouseTasks`), and the templated instructions.

The templates (``language="templates"``, the demo's fixed phrasings; :mod:`m3d2.synth.grammar` is the
generative alternative) name rooms, objects and spatial relations. Where the house makes a plain name ambiguous
they disambiguate by layout: "the bedroom with the plant" when there are two bedrooms, "the chair
closest to the window" when a room has two chairs; that is the situation the BSG paper claims BEV
perception helps with. Headings follow the Matterport3DSimulator: 0 faces +y, clockwise positive.
:func:`view_boxes` finds the discretised views (and boxes in them) that show an object.
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np

from m3d2.io.tasks import BBoxEntry
from m3d2.synth.catalog import KINDS

NOT_LANDMARKS = {"wall", "floor", "ceiling", "rug", "ceiling lamp", "box"}
VERBS = {
    "chair": ["wipe down", "bring me", "move"],
    "door": ["close", "open"],
    "table": ["clean", "wipe"],
    "picture": ["straighten", "dust"],
    "cabinet": ["open", "clean"],
    "cushion": ["fluff", "bring me"],
    "window": ["open", "clean"],
    "sofa": ["vacuum", "clean"],
    "bed": ["make", "tidy"],
    "chest_of_drawers": ["open", "dust"],
    "plant": ["water"],
    "sink": ["clean", "scrub"],
    "toilet": ["clean", "flush"],
    "tv_monitor": ["turn off", "dust"],
    "lighting": ["turn on", "turn off"],
    "shelving": ["dust", "tidy"],
    "appliances": ["clean", "check"],
}


@dataclass
class HouseTasks:
    """What the task generator needs to know about one house (world frame, metres)."""

    scan: str
    names: list[str]  # viewpoint ids, connectivity order
    positions: np.ndarray  # (N, 3)
    vp_room: list[int]
    included: np.ndarray  # (N,) bool
    graph: nx.Graph  # over included node indices, weight = distance
    room_types: list[str]
    object_names: list[str]  # category mapping names, O-line order
    object_rooms: list[int]
    object_centers: np.ndarray  # (M, 3)
    seen: dict[int, dict[int, BBoxEntry]]  # viewpoint index -> object index -> what the panorama sees of it
    object_colors: np.ndarray | None = None  # (M, 3) RGB in [0, 1]: albedo of the object's largest part
    object_sizes: np.ndarray | None = None  # (M, 3) box extents (dx, dy, dz) in metres, in the object's frame
    room_levels: list[int] | None = None  # level (storey) of every room, 0 = ground floor


def heading_between(a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    return float(np.arctan2(d[0], d[1]) % (2 * np.pi))


def _turn(delta: float) -> str:
    delta = (delta + np.pi) % (2 * np.pi) - np.pi
    if abs(delta) > np.deg2rad(135):
        return "turn around"
    if delta > np.deg2rad(35):
        return "turn right"
    if delta < -np.deg2rad(35):
        return "turn left"
    return "go straight"


class Describer:
    """Noun phrases for rooms and objects that stay unambiguous within the house."""

    def __init__(self, house: HouseTasks, rng: np.random.Generator):
        self.h, self.rng = house, rng

    def landmark_objects(self, room: int) -> list[int]:
        return [
            k
            for k, (n, r) in enumerate(zip(self.h.object_names, self.h.object_rooms))
            if r == room and n not in NOT_LANDMARKS
        ]

    def room(self, room: int) -> str:
        h = self.h
        kind = h.room_types[room]
        twins = [r for r, t in enumerate(h.room_types) if t == kind and r != room]
        if not twins:
            return f"the {kind}"
        mine = {h.object_names[k] for k in self.landmark_objects(room)}
        others = set().union(*({h.object_names[k] for k in self.landmark_objects(r)} for r in twins))
        unique = sorted(mine - others - {"door", "window", "picture"})
        if unique:
            return f"the {kind} with the {unique[self.rng.integers(len(unique))]}"
        return f"the other {kind}" if room > twins[0] else f"the first {kind}"

    def object(self, obj: int) -> str:
        """'the sofa', or 'the chair closest to the window' when the room has several chairs."""
        h = self.h
        name, room = h.object_names[obj], h.object_rooms[obj]
        same = [k for k in self.landmark_objects(room) if h.object_names[k] == name]
        if len(same) < 2:
            return f"the {name}"
        refs = [k for k in self.landmark_objects(room) if h.object_names[k] != name]
        refs += [k for k, n in enumerate(h.object_names) if n == "door" and h.object_rooms[k] == room]
        for ref in [refs[i] for i in self.rng.permutation(len(refs))]:
            d = np.linalg.norm(h.object_centers[same] - h.object_centers[ref], axis=1)
            order = np.argsort(d)
            if same[order[0]] == obj and d[order[1]] - d[order[0]] > 0.5:
                return f"the {name} closest to the {h.object_names[ref]}"
            if same[order[-1]] == obj and d[order[-1]] - d[order[-2]] > 0.5:
                return f"the {name} furthest from the {h.object_names[ref]}"
        return f"one of the {name}s"

    def nearest_object(self, vp: int, exclude=()) -> int | None:
        """The landmark object of the viewpoint's room nearest to it (within 2.5 m)."""
        cands = [k for k in self.landmark_objects(self.h.vp_room[vp]) if k not in exclude]
        if not cands:
            return None
        d = np.linalg.norm(self.h.object_centers[cands][:, :2] - self.h.positions[vp, :2], axis=1)
        k = int(np.argmin(d))
        return cands[k] if d[k] < 2.5 else None


def r2r_instructions(house: HouseTasks, path: list[int], heading: float, rng: np.random.Generator) -> list[str]:
    """Three instructions (different styles and detail) for a path of viewpoint indices."""
    desc = Describer(house, rng)
    pos = house.positions
    rooms = [house.vp_room[v] for v in path]
    goal_obj = desc.nearest_object(path[-1])
    stop = (
        f"{rng.choice(['next to', 'by', 'in front of', 'near'])} {desc.object(goal_obj)}"
        if goal_obj is not None
        else f"in {desc.room(rooms[-1])}"
    )
    first_turn = _turn(heading_between(pos[path[0]], pos[path[1]]) - heading)

    # Style 1: step by step with rooms and landmarks.
    steps = [
        f"{first_turn.capitalize()} and walk {'out of' if rooms[1] != rooms[0] else 'through'} {desc.room(rooms[0])}"
    ]
    used = {goal_obj}
    for k in range(1, len(path) - 1):
        if rooms[k] != rooms[k - 1]:
            steps.append(f"go through the door into {desc.room(rooms[k])}")
        turn = _turn(heading_between(pos[path[k]], pos[path[k + 1]]) - heading_between(pos[path[k - 1]], pos[path[k]]))
        lm = desc.nearest_object(path[k], exclude=used)
        if lm is not None and rng.random() < 0.7:
            used.add(lm)
            steps.append(f"walk past {desc.object(lm)}" + (f" and {turn}" if turn != "go straight" else ""))
        elif turn != "go straight":
            steps.append(turn)
    if rooms[-1] != rooms[-2]:
        steps.append(f"enter {desc.room(rooms[-1])}")
    one = ", ".join(steps) + f". Stop {stop}."

    # Style 2: goal-directed and short.
    two = f"Go to {desc.room(rooms[-1])} and stop {stop}."
    if rooms[-1] == rooms[0]:
        two = f"Walk across {desc.room(rooms[0])} and wait {stop}."

    # Style 3: turn by turn, few names.
    turns = [first_turn]
    for k in range(1, len(path) - 1):
        t = _turn(heading_between(pos[path[k]], pos[path[k + 1]]) - heading_between(pos[path[k - 1]], pos[path[k]]))
        if t != "go straight" and t != turns[-1]:
            turns.append(t)
    route = ", then ".join(turns[:3])
    three = f"{route.capitalize()}. Keep walking until you reach {desc.room(rooms[-1])}; wait {stop}."
    return [one, two, three]


def reverie_instructions(house: HouseTasks, path: list[int], obj: int, desc: Describer, classes, rng):
    """(short, long) fixed-phrasing REVERIE instructions for the target ``obj`` at the end of ``path``."""
    verb = VERBS[classes[KINDS[house.object_names[obj]].mpcat40].name]
    target = desc.object(obj)
    room = desc.room(house.object_rooms[obj])
    short = [
        f"Go to {room} and {rng.choice(verb)} {target}.",
        f"In {room}, {rng.choice(verb)} {target}.",
        f"{rng.choice(verb).capitalize()} {target} in {room}.",
    ]
    return short, [s[:-1] + f", starting from {desc.room(house.vp_room[path[0]])}." for s in short]


# Matterport3DSimulator discretised views: 12 headings x 3 elevations (-30, 0, +30 degrees), 640 x 480, vfov 60.
VIEW_W, VIEW_H = 640, 480
VIEW_F = (VIEW_H / 2) / np.tan(np.deg2rad(30))


def _view_axes(ix: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) of discretised view ``ix`` (12 headings x 3 elevations, 30 degrees apart)."""
    h = np.deg2rad((ix % 12) * 30.0)
    e = np.deg2rad((ix // 12 - 1) * 30.0)
    fwd = np.array([np.sin(h) * np.cos(e), np.cos(h) * np.cos(e), np.sin(e)])
    right = np.array([np.cos(h), -np.sin(h), 0.0])
    return fwd, right, np.cross(right, fwd)


VIEW_AXES = [_view_axes(ix) for ix in range(36)]  # computed once: view_boxes runs for every object of every viewpoint


def view_boxes(directions: np.ndarray) -> tuple[list[int], list[list[float]]]:
    """For (N, 3) world directions of an object's visible pixels seen from a panorama centre, the
    discretised view indices that show it (at least 20 points inside the view) and one ``[x, y, w, h]``
    box per view."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    visible_pos, boxes = [], []
    for ix, (fwd, right, up) in enumerate(VIEW_AXES):
        z = d @ fwd
        ok = z > 1e-3
        if ok.sum() < 20:
            continue
        x = VIEW_W / 2 + VIEW_F * (d[ok] @ right) / z[ok]
        y = VIEW_H / 2 - VIEW_F * (d[ok] @ up) / z[ok]
        inside = (x >= 0) & (x < VIEW_W) & (y >= 0) & (y < VIEW_H)
        if inside.sum() < 20:
            continue
        x, y = x[inside], y[inside]
        visible_pos.append(ix)
        boxes.append(
            [
                round(float(x.min()), 1),
                round(float(y.min()), 1),
                round(float(x.max() - x.min()), 1),
                round(float(y.max() - y.min()), 1),
            ]
        )
    return visible_pos, boxes
