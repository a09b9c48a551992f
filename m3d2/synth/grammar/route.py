"""What a walker meets along a path: headings and turn classes, legs, rooms, storeys and the objects passed.

Headings follow the Matterport3DSimulator: 0 faces +y, clockwise positive, so a positive heading change is a
right turn and the walker's right is ``(cos h, -sin h)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from m3d2.synth.grammar.lexicon import OVERHEAD
from m3d2.synth.grammar.referrer import LANDMARK_SKIP, Referrer
from m3d2.synth.instructions import HouseTasks, heading_between


def wrap_angle(angle: float) -> float:
    """An angle in radians wrapped to [-pi, pi)."""
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def turn_class(delta: float) -> tuple[str, str | None]:
    """(kind, side) of a heading change in radians: kind is straight (under 30 degrees), slight (30 to 60),
    turn (60 to 135) or around; side is left or right (clockwise positive is right)."""
    d = np.degrees(wrap_angle(delta))
    if abs(d) > 135:
        return "around", None
    if abs(d) < 30:
        return "straight", None
    return ("slight" if abs(d) < 60 else "turn"), ("right" if d > 0 else "left")


@dataclass(frozen=True)
class Pass:
    """An object passed while walking an edge of a path, on one side of the walking direction."""

    obj: int
    edge: int
    along: float  # metres from the start of the path
    side: str  # "left" or "right"
    lateral: float  # metres from the walked line


GOAL_REACH = 0.8  # metres before (or past) the goal along the last edge that count as 'at the goal'


class Route:
    """What a walker meets along a path: edge headings, turn classes, legs (runs of edges without a turn of 60
    degrees or more),
    rooms, storey changes and the objects passed on each side (visible from the edge's ends).

    An object counts as passed on a side when its centre projects inside an edge (25 cm clear of its ends) at
    0.4 to 2.5 m from the line; objects near an edge's end or near those lateral bounds are ``unsure``, so that
    a count ("the second door on your left") is only said where no object of the class is doubtful. Objects
    within ``GOAL_REACH`` of the goal along the last edge are where the walker stops: neither passed nor unsure.
    """

    def __init__(self, house: HouseTasks, path: list[int], heading: float | None, ref: Referrer):
        self.h, self.path, self.ref = house, path, ref
        pos = np.asarray(house.positions, dtype=np.float64)[path]
        self.headings = [heading_between(a, b) for a, b in zip(pos, pos[1:])]
        self.start_heading = self.headings[0] if heading is None else heading
        prev = [self.start_heading, *self.headings[:-1]]
        self.angles = [float(np.degrees(wrap_angle(h - p))) for h, p in zip(self.headings, prev)]  # + is right
        self.turns = [turn_class(np.radians(a)) for a in self.angles]
        self.rooms = [house.vp_room[v] for v in path]
        seg = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
        self.arc = np.r_[0.0, np.cumsum(seg)]
        self.legs: list[list[int]] = []
        for k, (kind, _) in enumerate(self.turns):
            if k == 0 or kind in ("turn", "around"):  # slight bends stay inside a leg
                self.legs.append([])
            self.legs[-1].append(k)
        self.passes, self.unsure, self.through, self.overhead, self.at_goal = self._passes(pos)

    def _visible(self, obj: int, vp: int) -> bool:
        h = self.h
        return obj in h.seen.get(vp, {}) or h.object_rooms[obj] == h.vp_room[vp]

    def _candidates(self) -> list[int]:
        h = self.h
        return [k for k, n in enumerate(h.object_names) if n not in LANDMARK_SKIP]

    def _passes(self, pos: np.ndarray):
        """(passes, unsure objects, {edge: a door walked through}, {edge: [a rug walked over or a ceiling lamp
        walked under]}, objects by the goal)."""
        passes, unsure, through, overhead, at_goal = [], set(), {}, {}, set()
        cands = self._candidates()
        flat = [k for k, n in enumerate(self.h.object_names) if n in OVERHEAD]
        for e, (a, b) in enumerate(zip(self.path, self.path[1:])):
            last = e == len(self.path) - 2
            d = pos[e + 1, :2] - pos[e, :2]
            L = float(np.linalg.norm(d))
            u = d / L
            right = np.array([u[1], -u[0]])
            for k in cands:
                if not (self._visible(k, a) or self._visible(k, b)):
                    continue
                rel = self.ref.xy[k] - pos[e, :2]
                t, lat = float(rel @ u), float(rel @ right)
                if last and t > L - GOAL_REACH and abs(lat) < 3.0:
                    at_goal.add(k)  # where the walker stops: not passed
                    continue
                inside, near = 0.25 < t < L - 0.25, -0.6 < t < L + 0.6
                if inside and 0.4 < abs(lat) < 2.5:
                    passes.append(Pass(k, e, float(self.arc[e]) + t, "right" if lat > 0 else "left", abs(lat)))
                elif inside and abs(lat) <= 0.15 and self.h.object_names[k] == "door":
                    through[e] = k
                elif near and abs(lat) < 3.0:
                    unsure.add(k)
            for k in flat:
                rel = self.ref.xy[k] - pos[e, :2]
                if (
                    0.5 < float(rel @ u) < L - 0.5
                    and abs(float(rel @ right)) < 0.5
                    and self.h.object_rooms[k]
                    in (
                        self.rooms[e],
                        self.rooms[e + 1],
                    )
                ):
                    overhead.setdefault(e, []).append(k)
        for k in {p.obj for p in passes}:
            if len({p.side for p in passes if p.obj == k}) > 1:
                unsure.add(k)
        passes.sort(key=lambda p: p.along)
        return passes, unsure - at_goal, through, overhead, at_goal

    def countable(self, surface: str, exclude: tuple[int, ...] = ()) -> bool:
        """Whether every object that 'the <surface>' may name is clearly passed on one side or clearly not
        passed, so that counting them along the path is true."""
        return not (set(self.ref.matches(surface)) & self.unsure) - set(exclude)

    def side_passes(self, surface: str, side: str, before: float = np.inf) -> list[Pass]:
        """First passes of distinct objects named by surface on one side, before an arc length, in order."""
        objs = set(self.ref.matches(surface))
        out, seen = [], set()
        for p in self.passes:
            if p.obj in objs and p.side == side and p.along < before and p.obj not in seen:
                seen.add(p.obj)
                out.append(p)
        return out

    def level_change(self, j: int) -> int:
        """Storeys climbed (positive) or descended between node j - 1 and node j."""
        lv = self.ref.levels
        return lv[self.rooms[j]] - lv[self.rooms[j - 1]]
