"""Large houses for the benchmark preset: corridors, open-plan rooms, repeated room kinds and two storeys.

A storey is a row of columns crossed by a corridor: a band of rooms on each side of it, every room opening onto
the corridor (closets may open onto the neighbouring room instead), corridor segments joined by open passages,
the shared rooms (living, dining, kitchen, family, entry) often one open-plan space. A two-storey house stacks a
second storey on the same columns; a straight staircase along the outer wall of one column climbs from the lower
"stairs" room to the one above it, through an opening in the ceiling below and the floor above, guarded by a
railing upstairs; viewpoints on its treads join the two navigation graphs as the stair viewpoints of real scans do.

Everything reuses the small-house machinery of :mod:`m3d2.synth.layout` (walls, windows, furnishing, the
Poisson-disk viewpoints); each storey is laid out at z = 0 and lifted to its floor height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import box as shapely_box

from m3d2.annotations import class_by_mpcat40
from m3d2.synth.catalog import KINDS, WOODS, _jitter, railing, stairs
from m3d2.synth.layout import (
    DOOR_WIDTH,
    WALL_HALF,
    Door,
    Layout,
    Room,
    SceneObject,
    _furnish,
    _move_to_world,
    _object,
    _structure,
    _viewpoints,
    _windows,
)
from m3d2.synth.parts import Part

STEP_RISE, STEP_RUN, STAIR_WIDTH = 0.19, 0.26, 1.1
BOTTOM_LANDING = 1.1
CLEARANCE = (0.4, 0.3)  # viewpoints this far from walls and furniture (m): real scans stand closer than the demo's
# Room kinds per storey: the ones every storey has, then the pool the other rooms are drawn from.
GROUND_REQUIRED = ["living room", "kitchen", "dining room", "bedroom", "bathroom", "entryway"]
GROUND_POOL = ["bedroom", "bathroom", "office", "laundry room", "closet", "family room", "porch", "bedroom"]
UPPER_REQUIRED = ["bedroom", "bedroom", "bathroom"]
UPPER_POOL = ["bedroom", "bathroom", "office", "closet", "family room", "laundry room", "bedroom"]
# Corridors and stair rooms keep their floor free: only things on the walls and the ceiling.
CORRIDOR_CONTENTS = [("picture", (1, 2), 0.9), ("mirror", (1, 1), 0.2), ("ceiling lamp", (1, 1), 0.8)]
# The shared rooms of a house: neighbours among them are often one open-plan space (a wide opening, no door), and
# they often open onto the corridor the same way, as living areas of real houses do.
OPEN_ROOMS = {"living room", "dining room", "kitchen", "family room", "entryway", "porch"}
P_WIDE_ONTO_CORRIDOR = 0.5  # a shared room opens onto the corridor through a wide opening (else a door)
P_OPEN_PLAN = 0.8  # two neighbouring shared rooms are one open-plan space (else a door, 25 %, or a wall)
P_SIDE_DOOR = 0.25
COLUMNS = {1: (7, 10), 2: (5, 8)}  # columns of a one- / two-storey house: [low, high)
BAND_DEPTH = (3.6, 5.2)  # depth of the room bands either side of the corridor (m)


@dataclass
class Storey:
    """The rooms and doors of one storey (house frame, laid out at z = 0) and its floor height ``base``."""

    level: int
    base: float
    rooms: list[Room]
    doors: list[Door]


def _columns(rng, n: int, stair_column: int | None, stair_length: float) -> np.ndarray:
    widths = rng.uniform(3.0, 5.2, n)
    if stair_column is not None:
        widths[stair_column] = stair_length + BOTTOM_LANDING + rng.uniform(1.7, 2.3)  # landings at both ends
    return np.r_[0.0, np.cumsum(widths)]


def _room_types(rng, n: int, required: list[str], pool: list[str]) -> list[str]:
    types = required[:n] + [pool[i] for i in rng.integers(len(pool), size=max(0, n - len(required)))]
    return [types[i] for i in rng.permutation(n)]


def _storey(rng, level, base, height, xs, ys, types, stair_column, first_index) -> Storey:
    """Rooms of one storey: band 0 (y in ys[0..1]), the corridor (ys[1..2]), band 1 (ys[2..3]); the stair room, if
    any, is band 0's room in ``stair_column``."""
    nx = len(xs) - 1
    rooms: list[Room] = []

    def add(kind, x0, x1, y0, y1):
        rooms.append(Room(first_index + len(rooms), kind, np.array([x0, y0]), np.array([x1, y1]), height, level, base))
        return rooms[-1]

    kinds = iter(types)
    band0 = [add("stairs" if i == stair_column else next(kinds), xs[i], xs[i + 1], ys[0], ys[1]) for i in range(nx)]
    hall = [add("hallway", xs[i], xs[i + 1], ys[1], ys[2]) for i in range(nx)]
    band1 = [add(next(kinds), xs[i], xs[i + 1], ys[2], ys[3]) for i in range(nx)]
    doors: list[Door] = []

    def door(a: Room, b: Room, axis: int, width=DOOR_WIDTH, frame=True):
        """A door in the wall a shares with b (a on the low side), at random along the shared part; an open
        passage (no frame) is centred on it."""
        other = 1 - axis
        lo, hi = max(a.lo[other], b.lo[other]), min(a.hi[other], b.hi[other])
        margin = 0.5 + width / 2
        center = rng.uniform(lo + margin, hi - margin) if frame else (lo + hi) / 2
        doors.append(Door((a.index, b.index), axis, float(a.hi[axis]), float(center), width, frame=frame))

    for i in range(nx):
        if i + 1 < nx:  # corridor joints: open passages nearly as wide as the corridor
            door(hall[i], hall[i + 1], 0, width=float(ys[2] - ys[1] - 0.7), frame=False)
        for band, depth, low in ((band0, ys[1] - ys[0], True), (band1, ys[3] - ys[2], False)):
            room = band[i]
            neighbour = band[i + 1] if i + 1 < nx else None
            plain = neighbour is not None and neighbour.type not in ("stairs", "closet")
            if room.type == "closet" and plain and rng.random() < 0.5:  # a walk-in closet of the next room
                door(room, neighbour, 0)
                continue
            wide = room.type in OPEN_ROOMS and rng.random() < P_WIDE_ONTO_CORRIDOR
            opening = {"width": float(xs[i + 1] - xs[i] - 1.2), "frame": False} if wide else {}
            if low:
                door(room, hall[i], 1, **opening)
            else:
                door(hall[i], room, 1, **opening)
            if neighbour is None or "stairs" in (room.type, neighbour.type):
                continue
            if {room.type, neighbour.type} <= OPEN_ROOMS and rng.random() < P_OPEN_PLAN:
                door(room, neighbour, 0, width=float(depth - 1.2), frame=False)
            elif rng.random() < P_SIDE_DOOR:
                door(room, neighbour, 0)
    return Storey(level, base, rooms, doors)


def _lift(objects: list[SceneObject], dz: float) -> None:
    """Move a storey's objects (laid out at z = 0) up to its floor height."""
    for o in objects:
        o.parts = [Part(p.vertices + [0.0, 0.0, dz], p.faces, p.color) for p in o.parts]
        o.position = o.position + [0.0, 0.0, dz]
        o.zrange = (o.zrange[0] + dz, o.zrange[1] + dz)


class Staircase:
    """A straight flight along the outer wall (y = y0) of the lower stair room, climbing toward +x or -x."""

    def __init__(self, rng, lower: Room, upper: Room, rise: float):
        self.lower, self.upper = lower.index, upper.index
        self.steps = int(np.ceil(rise / STEP_RISE))
        self.run = (self.steps - 1) * STEP_RUN
        self.rise = rise
        self.up = 1.0 if rng.random() < 0.5 else -1.0  # climbing direction along x
        self.y = lower.lo[1] + WALL_HALF + 0.01 + STAIR_WIDTH / 2
        # A 1.1 m landing at the foot; the rest of the room (at least 1.7 m) is the exit at the top, so that the
        # way round the railing end stays wide enough to walk.
        self.x_bottom = lower.lo[0] + BOTTOM_LANDING if self.up > 0 else lower.hi[0] - BOTTOM_LANDING
        self.x_top = self.x_bottom + self.up * self.run
        x0, x1 = sorted((self.x_bottom, self.x_top))
        self.hole = (np.array([x0, lower.lo[1]]), np.array([x1, self.y + STAIR_WIDTH / 2 + 0.03]))

    def objects(self, rng) -> tuple[SceneObject, SceneObject]:
        """The flight (in the lower room) and the railing round the opening (in the upper one). Their collision
        footprints also cover the landing at the foot and the exit at the top, so that nothing is put there."""
        yaw = 0.0 if self.up > 0 else np.pi
        mid = np.array([(self.x_bottom + self.x_top) / 2, self.y, 0.0])
        flight = stairs(self.run, STAIR_WIDTH, self.rise, self.steps, _jitter(rng, WOODS[rng.integers(len(WOODS))]))
        lo_obj = _object("stairs", self.lower, flight, yaw, mid, rng, zrange=(0.0, self.rise))
        lo_obj.footprint = self._clear(self.x_bottom, 1.0)
        length, width = self.hole[1] - self.hole[0]
        guard = railing(length, width, _jitter(rng, (0.85, 0.85, 0.82), 0.05), closed_end=-self.up)
        centre = np.r_[(self.hole[0] + self.hole[1]) / 2, 0.0]
        up_obj = _object("railing", self.upper, guard, 0.0, centre, rng, zrange=(0.0, 0.95))
        up_obj.footprint = self._clear(self.x_top, 1.0)
        return lo_obj, up_obj

    def _clear(self, x_end: float, reach: float):
        """The opening's rectangle grown by ``reach`` metres beyond its end at ``x_end``."""
        (x0, y0), (x1, y1) = self.hole
        if x_end <= x0 + 1e-9:
            x0 -= reach
        else:
            x1 += reach
        return shapely_box(x0, y0 + WALL_HALF + 0.011, x1, y1)

    def viewpoints(self) -> tuple[list, list]:
        """(xy, room, floor height above the lower storey) of the landing below, three treads and the landing
        above: consecutive ones 1.5-2.2 m apart, each segment clear of the steps at knee height."""
        r = self.rise / self.steps
        out_low = [(np.array([self.x_bottom - self.up * 0.6, self.y]), self.lower, 0.0)]
        treads = sorted({max(1, self.steps // 4), self.steps // 2, self.steps - 2})
        for k in treads:  # tread k spans run positions k*t..(k+1)*t and its top is (k+1) rise
            x = self.x_bottom + self.up * (k + 0.5) * STEP_RUN
            out_low.append((np.array([x, self.y]), self.lower, (k + 1) * r))
        out_up = [(np.array([self.x_top + self.up * 0.6, self.y]), self.upper, 0.0)]
        return out_low, out_up


def generate_large_layout(
    rng: np.random.Generator, viewpoint_spacing: float = 2.0, two_storeys: float = 0.5, refill: float | None = None
) -> Layout:
    """Lay out one large house (a corridor plan, one or two storeys). All 17 classes are present. ``refill``: the
    second viewpoint fill of :func:`m3d2.synth.layout._viewpoints`."""
    needed = set(class_by_mpcat40())
    for _ in range(50):
        n_storeys = 2 if rng.random() < two_storeys else 1
        nx = int(rng.integers(*COLUMNS[n_storeys]))
        height = float(rng.uniform(2.6, 2.9))
        rise = height + 0.1  # the slab between storeys is the lower ceiling plus the upper floor
        stair_column = int(rng.integers(nx)) if n_storeys == 2 else None
        stair_length = (int(np.ceil(rise / STEP_RISE)) - 1) * STEP_RUN
        xs = _columns(rng, nx, stair_column, stair_length)
        ys = np.cumsum([0.0, rng.uniform(*BAND_DEPTH), rng.uniform(1.8, 2.3), rng.uniform(*BAND_DEPTH)])
        storeys = []
        for level in range(n_storeys):
            required, pool = (GROUND_REQUIRED, GROUND_POOL) if level == 0 else (UPPER_REQUIRED, UPPER_POOL)
            n_rooms = 2 * nx - (stair_column is not None)
            types = _room_types(rng, n_rooms, required, pool)
            first = sum(len(s.rooms) for s in storeys)
            storeys.append(_storey(rng, level, level * rise, height, xs, ys, types, stair_column, first))
        rooms = [r for s in storeys for r in s.rooms]
        doors = [d for s in storeys for d in s.doors]
        stair = None
        if n_storeys == 2:
            lower, upper = storeys[0].rooms[stair_column], storeys[1].rooms[stair_column]
            stair = Staircase(rng, lower, upper, rise)
            flight, guard = stair.objects(rng)
            low_vps, up_vps = stair.viewpoints()
        bounds = ((xs[0], ys[0]), (xs[-1], ys[-1]))
        objects: list[SceneObject] = []
        xyz, owners, heights = [], [], []
        for s in storeys:
            mine: list[SceneObject] = []
            for room in s.rooms:
                is_stair_room = stair is not None and room.type == "stairs"
                holes = {}
                if is_stair_room:
                    holes = {"ceiling_hole": stair.hole} if s.level == 0 else {"floor_hole": stair.hole}
                mine += _structure(rng, room, s.doors, **holes)
            fixed = []
            if stair is not None:  # before anything else is placed, so that furniture keeps clear of it
                mine.append(flight if s.level == 0 else guard)
                fixed = low_vps if s.level == 0 else up_vps
            for room in s.rooms:
                _windows(rng, room, s.doors, bounds, mine)
            for room in s.rooms:
                transit = room.type == "stairs" or room.lo[1] == ys[1] and room.hi[1] == ys[2]  # stair room, corridor
                _furnish(rng, room, s.doors, mine, CORRIDOR_CONTENTS if transit else None)
            fixed_xy = [(xy, r) for xy, r, _ in fixed]
            p, w, h = _viewpoints(rng, s.rooms, s.doors, mine, viewpoint_spacing, fixed_xy, CLEARANCE, refill)
            lift = np.zeros(len(p))
            lift[: len(fixed)] = [z for _, _, z in fixed]
            xyz.append(p + np.c_[np.zeros((len(p), 2)), s.base + lift])
            owners += w
            heights.append(h)
            offset = len(objects)
            for o in mine:
                if o.support is not None:
                    o.support += offset
            _lift(mine, s.base)
            objects += mine
        present = {KINDS[o.name].mpcat40 for o in objects if o.name in KINDS}
        if needed <= present:
            break
    else:
        raise RuntimeError("could not lay out a large house holding all 17 classes")

    layout = Layout(rooms, doors, objects, np.concatenate(xyz), owners, np.concatenate(heights))
    _move_to_world(rng, layout)
    return layout
