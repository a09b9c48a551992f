"""Procedural house layout: a grid of typed rooms, walls with door openings, windows, furniture and viewpoints.

Everything is laid out in a house frame (rooms axis-aligned, floor at z = 0) and then moved to the world
by one rigid transform (a random turn about +z and a translation), so that walls, furniture and boxes all
have arbitrary world yaw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry import box as shapely_box
from shapely.ops import unary_union

from m3d2.annotations import class_by_mpcat40
from m3d2.geometry import canonical_boxes, rotation_z
from m3d2.synth.catalog import KINDS, ON_TOP, ROOM_CODES, ROOM_CONTENTS, door_frame
from m3d2.synth.parts import Part, box, local_extent, place_parts

WALL_HALF = 0.06  # each room's wall slab is this thick; two rooms make a 12 cm wall
DOOR_WIDTH, DOOR_HEIGHT = 0.9, 2.1
REQUIRED_ROOMS = ["living room", "bedroom", "kitchen", "bathroom"]
EXTRA_ROOMS = ["bedroom", "office", "dining room", "hallway", "living room"]


@dataclass
class Room:
    index: int
    type: str
    lo: np.ndarray  # (2,) house frame
    hi: np.ndarray
    height: float
    level: int = 0  # storey, 0 = ground floor
    base: float = 0.0  # floor height of the storey in the house frame

    @property
    def code(self) -> str:
        return ROOM_CODES[self.type]

    @property
    def polygon(self) -> Polygon:
        return shapely_box(*self.lo, *self.hi)


@dataclass
class Door:
    rooms: tuple[int, int]
    axis: int  # the wall line is x = c (axis 0) or y = c (axis 1)
    line: float  # c
    center: float  # position of the opening centre along the wall
    width: float = DOOR_WIDTH
    height: float = DOOR_HEIGHT
    frame: bool = True  # False: an open passage (corridor joints, open-plan rooms), no door object


@dataclass
class SceneObject:
    """One object: its category mapping name, region, parts (house frame until moved) and its exact box."""

    name: str
    region: int
    parts: list[Part]
    yaw: float  # house-frame yaw of the object's local frame
    local_lo: np.ndarray  # (3,) tight bounds of the parts in the object-local frame
    local_hi: np.ndarray
    position: np.ndarray  # (3,) local origin in the house frame
    footprint: Polygon | None = None  # house-frame footprint for collision tests (None: no collisions)
    zrange: tuple[float, float] = (0.0, 0.0)
    support: int | None = None  # index of the object it stands on
    texture_seed: int = 0
    face_less: bool = False  # listed in the .house but with no mesh faces (real files have such objects)

    def box(self) -> np.ndarray:
        """(7,) canonical box in the frame the object currently lives in."""
        c_local = (self.local_lo + self.local_hi) / 2
        size = self.local_hi - self.local_lo
        c = rotation_z(self.yaw) @ c_local + self.position
        return canonical_boxes(np.r_[c, size, self.yaw])[0]


@dataclass
class Layout:
    rooms: list[Room]
    doors: list[Door]
    objects: list[SceneObject]
    viewpoints: np.ndarray  # (N, 3) camera centres, house frame
    viewpoint_rooms: list[int]
    camera_heights: np.ndarray  # (N,) height above the floor
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))  # house frame -> world


def _room_grid(rng) -> tuple[list[Room], np.ndarray, np.ndarray]:
    nx, ny = [(2, 2), (3, 2), (2, 3)][rng.integers(3)]
    xs = np.r_[0.0, np.cumsum(rng.uniform(3.6, 5.4, nx))]
    ys = np.r_[0.0, np.cumsum(rng.uniform(3.6, 5.4, ny))]
    height = float(rng.uniform(2.6, 3.0))
    n = nx * ny
    types = REQUIRED_ROOMS + [EXTRA_ROOMS[i] for i in rng.integers(len(EXTRA_ROOMS), size=n - 4)]
    types = [types[i] for i in rng.permutation(n)]
    rooms = []
    for j in range(ny):
        for i in range(nx):
            k = j * nx + i
            rooms.append(Room(k, types[k], np.array([xs[i], ys[j]]), np.array([xs[i + 1], ys[j + 1]]), height))
    return rooms, xs, ys


def _doors(rng, rooms: list[Room], nx: int) -> list[Door]:
    """A random spanning tree of the room adjacency plus a few extra doors."""
    adj = []
    for r in rooms:
        i = r.index % nx
        if i + 1 < nx:
            adj.append((r.index, r.index + 1, 0))
        if any(o.index == r.index + nx for o in rooms):
            adj.append((r.index, r.index + nx, 1))
    order = rng.permutation(len(adj))
    parent = list(range(len(rooms)))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    chosen = []
    for k in order:
        a, b, _ = adj[k]
        if find(a) != find(b):
            parent[find(a)] = find(b)
            chosen.append(k)
        elif rng.random() < 0.3:
            chosen.append(k)
    doors = []
    for k in sorted(chosen):
        a, b, axis = adj[k]
        ra, rb = rooms[a], rooms[b]
        line = ra.hi[axis]  # shared wall: x = ra.hi[0] (axis 0) or y = ra.hi[1] (axis 1)
        other = 1 - axis
        lo, hi = max(ra.lo[other], rb.lo[other]), min(ra.hi[other], rb.hi[other])
        margin = 0.5 + DOOR_WIDTH / 2
        doors.append(Door((a, b), axis, float(line), float(rng.uniform(lo + margin, hi - margin))))
    return doors


def _sides(room: Room):
    """The four walls of a room: (axis of the wall line, line coordinate, along-lo, along-hi, inward normal)."""
    (x0, y0), (x1, y1) = room.lo, room.hi
    return [
        (1, y0, x0, x1, np.array([0.0, 1.0])),
        (1, y1, x0, x1, np.array([0.0, -1.0])),
        (0, x0, y0, y1, np.array([1.0, 0.0])),
        (0, x1, y0, y1, np.array([-1.0, 0.0])),
    ]


def _side_doors(room: Room, doors: list[Door], axis: int, line: float) -> list[Door]:
    return [d for d in doors if room.index in d.rooms and d.axis == axis and abs(d.line - line) < 1e-9]


def _yaw_facing(normal: np.ndarray) -> float:
    """Yaw that turns local +y onto the 2-D ``normal``."""
    return float(np.arctan2(-normal[0], normal[1]))


def _slab(lo, hi, z, color, hole=None) -> list[Part]:
    """A 5 cm slab over the rectangle ``lo``..``hi`` with its top at ``z``, with an optional rectangular ``hole``
    (lo, hi) cut out (the stair opening between two storeys): up to four boxes round it."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if hole is None:
        return [box([*(hi - lo), 0.05], [*(lo + hi) / 2, z - 0.025], color)]
    h_lo, h_hi = np.maximum(hole[0], lo), np.minimum(hole[1], hi)
    pieces = [  # full-depth strips left and right of the hole, then below and above it
        (lo, np.array([h_lo[0], hi[1]])),
        (np.array([h_hi[0], lo[1]]), hi),
        (np.array([h_lo[0], lo[1]]), np.array([h_hi[0], h_lo[1]])),
        (np.array([h_lo[0], h_hi[1]]), np.array([h_hi[0], hi[1]])),
    ]
    return [box([*(b - a), 0.05], [*(a + b) / 2, z - 0.025], color) for a, b in pieces if np.all(b - a > 1e-6)]


def _structure(rng, room: Room, doors: list[Door], floor_hole=None, ceiling_hole=None) -> list[SceneObject]:
    """Walls (one object per side, split around door openings), floor, ceiling and door frames; the holes are
    the stair opening of a two-storey house (in the upper room's floor, the lower room's ceiling)."""
    out = []
    H = room.height
    wall_color = np.clip(np.array([0.86, 0.84, 0.78]) + rng.uniform(-0.08, 0.05, 3), 0, 1)
    for axis, line, a0, a1, normal in _sides(room):
        inner = line + normal[axis] * WALL_HALF / 2
        cuts = sorted((d.center - d.width / 2, d.center + d.width / 2) for d in _side_doors(room, doors, axis, line))
        pieces, start = [], a0
        for lo, hi in cuts:
            pieces.append((start, lo, 0.0, H))
            pieces.append((lo, hi, DOOR_HEIGHT, H))
            start = hi
        pieces.append((start, a1, 0.0, H))
        parts = []
        for lo, hi, zlo, zhi in pieces:
            if hi - lo < 1e-6:
                continue
            mid = (lo + hi) / 2
            c = [inner, mid] if axis == 0 else [mid, inner]
            size = [WALL_HALF, hi - lo] if axis == 0 else [hi - lo, WALL_HALF]
            parts.append(box([*size, zhi - zlo], [*c, (zlo + zhi) / 2], wall_color))
        out.append(_static("wall", room.index, parts, rng))
    floor_color = np.clip(np.array([0.6, 0.45, 0.3]) + rng.uniform(-0.15, 0.15, 3), 0, 1)
    out.append(_static("floor", room.index, _slab(room.lo, room.hi, 0.0, floor_color, floor_hole), rng))
    ceiling = _slab(room.lo, room.hi, H + 0.05, (0.93, 0.93, 0.92), ceiling_hole)
    out.append(_static("ceiling", room.index, ceiling, rng))
    for d in doors:
        if d.rooms[0] != room.index or not d.frame:
            continue
        pos = np.array([d.line, d.center, 0.0]) if d.axis == 0 else np.array([d.center, d.line, 0.0])
        yaw = np.pi / 2 if d.axis == 0 else 0.0  # local x runs along the wall
        parts = door_frame(rng, d.width, d.height, 2 * WALL_HALF + 0.04)
        out.append(_object("door", room.index, parts, yaw, pos, rng, collide=True, zrange=(0.0, d.height)))
    return out


def _static(name, region, parts, rng) -> SceneObject:
    lo, hi = local_extent(parts)
    return SceneObject(name, region, parts, 0.0, lo, hi, np.zeros(3), texture_seed=int(rng.integers(2**31)))


def _object(name, region, local_parts, yaw, position, rng, collide=True, zrange=None) -> SceneObject:
    lo, hi = local_extent(local_parts)
    position = np.asarray(position, dtype=np.float64)
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    R = rotation_z(yaw)[:2, :2]
    footprint = Polygon(corners @ R.T + position[:2]) if collide else None
    if zrange is None:
        zrange = (position[2] + lo[2], position[2] + hi[2])
    return SceneObject(
        name,
        region,
        place_parts(local_parts, yaw, position),
        float(yaw),
        lo,
        hi,
        position,
        footprint,
        zrange,
        texture_seed=int(rng.integers(2**31)),
    )


class _Placer:
    """Places objects in one room without collisions (footprint overlap with overlapping height ranges)."""

    def __init__(self, rng, room: Room, doors: list[Door], placed: list[SceneObject]):
        self.rng, self.room, self.placed = rng, room, placed
        inner = shapely_box(*(room.lo + WALL_HALF + 0.01), *(room.hi - WALL_HALF - 0.01))
        self.inner = inner
        # Keep the floor in front of every door free, so that doorways stay passable.
        zones = []
        for d in doors:
            if room.index not in d.rooms:
                continue
            w, depth = d.width / 2 + 0.35, 1.3
            if d.axis == 0:
                zones.append(shapely_box(d.line - depth, d.center - w, d.line + depth, d.center + w))
            else:
                zones.append(shapely_box(d.center - w, d.line - depth, d.center + w, d.line + depth))
        self.door_zone = unary_union(zones) if zones else Polygon()

    def free(self, obj: SceneObject, ignore: int | None = None, gap: float = 0.04) -> bool:
        fp = obj.footprint
        if fp is None:
            return True
        if not self.inner.contains(fp):
            return False
        zlo, zhi = obj.zrange
        if zlo < DOOR_HEIGHT and fp.intersects(self.door_zone):
            return False
        grown = fp.buffer(gap)
        for k, o in enumerate(self.placed):
            if k == ignore or o.footprint is None or o.region != self.room.index and o.name != "door":
                continue
            if o.zrange[0] < zhi and zlo < o.zrange[1] and grown.intersects(o.footprint):
                return False
        return True

    def try_place(self, name: str, tries: int = 60) -> SceneObject | None:
        kind = KINDS[name]
        parts = kind.build(self.rng)
        lo, hi = local_extent(parts)
        room = self.room
        for _ in range(tries):
            if kind.mount == "wall" or kind.mount == "hang":
                axis, line, a0, a1, normal = _sides(room)[self.rng.integers(4)]
                half_w = (hi[0] - lo[0]) / 2
                if a1 - a0 < 2 * half_w + 0.3:
                    continue
                along = self.rng.uniform(a0 + half_w + 0.15, a1 - half_w - 0.15)
                offset = WALL_HALF + 0.01 - lo[1]  # back of the object touches the wall
                jitter = np.deg2rad(self.rng.normal(0, 1.5)) if kind.mount == "wall" else 0.0
                yaw = _yaw_facing(normal) + jitter
                xy = np.array([line, along]) if axis == 0 else np.array([along, line])
                xy = xy + normal * (offset + abs(np.sin(jitter)) * half_w)
                z = self.rng.uniform(*kind.hang_height) if kind.mount == "hang" else 0.0
                obj = _object(name, room.index, parts, yaw, [*xy, z], self.rng)
                if kind.mount == "hang":
                    obj.zrange = (z + lo[2] - 0.05, z + hi[2] + 0.05)
            elif kind.mount == "free":
                xy = self.rng.uniform(room.lo + 0.4, room.hi - 0.4)
                obj = _object(name, room.index, parts, self.rng.uniform(0, 2 * np.pi), [*xy, 0.0], self.rng)
            elif kind.mount == "ceiling":
                xy = (room.lo + room.hi) / 2 + self.rng.uniform(-0.6, 0.6, 2)
                obj = _object(name, room.index, parts, self.rng.uniform(0, np.pi), [*xy, room.height], self.rng)
            elif kind.mount == "flat":
                xy = (room.lo + room.hi) / 2 + self.rng.uniform(-0.5, 0.5, 2)
                obj = _object(name, room.index, parts, self.rng.uniform(0, np.pi), [*xy, 0.0], self.rng, collide=False)
                if self.inner.contains(
                    Polygon(
                        np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
                        @ rotation_z(obj.yaw)[:2, :2].T
                        + xy
                    )
                ):
                    return obj
                continue
            else:
                raise ValueError(f"kind {name} has mount {kind.mount!r}; place it with try_place_on")
            if self.free(obj):
                return obj
        return None

    def try_place_around(self, name: str, table: SceneObject, tries: int = 30) -> SceneObject | None:
        """A chair facing a table, at one of its sides."""
        parts = KINDS[name].build(self.rng)
        half = (table.local_hi - table.local_lo)[:2] / 2
        R = rotation_z(table.yaw)[:2, :2]
        center = R @ ((table.local_lo + table.local_hi)[:2] / 2) + table.position[:2]
        for _ in range(tries):
            side = self.rng.integers(4)
            axis, sign = side % 2, 1 if side < 2 else -1
            local = np.zeros(2)
            local[axis] = sign * (half[axis] + 0.25)
            local[1 - axis] = self.rng.uniform(-0.6, 0.6) * half[1 - axis]
            xy = R @ local + center
            to_table = center - xy
            yaw = _yaw_facing(to_table / np.linalg.norm(to_table)) + np.deg2rad(self.rng.normal(0, 12))
            obj = _object(name, self.room.index, parts, yaw, [*xy, 0.0], self.rng)
            if self.free(obj):
                return obj
        return None

    def try_place_on(self, name: str, support_index: int, tries: int = 20) -> SceneObject | None:
        support = self.placed[support_index]
        parts = KINDS[name].build(self.rng)
        lo, hi = local_extent(parts)
        top = {"sofa": 0.42, "bed": 0.52}.get(support.name, support.local_hi[2])
        s_half = (support.local_hi - support.local_lo)[:2] / 2
        s_center = (support.local_lo + support.local_hi)[:2] / 2
        R = rotation_z(support.yaw)[:2, :2]
        for _ in range(tries):
            room_left = np.maximum(s_half - np.linalg.norm(hi[:2] - lo[:2]) / 2, 0.3 * s_half)
            local = s_center + self.rng.uniform(-room_left, room_left)
            if support.name in ("sofa", "bed"):  # against the back / headboard
                local[1] = support.local_lo[1] + 0.25 + (hi[1] - lo[1]) / 2
            xy = R @ local + support.position[:2]
            yaw = support.yaw + np.deg2rad(self.rng.normal(0, 10))
            obj = _object(name, self.room.index, parts, yaw, [*xy, top + support.position[2]], self.rng)
            obj.support = support_index
            if self.free(obj, ignore=support_index, gap=0.01):
                return obj
        return None


def _furnish(rng, room: Room, doors: list[Door], objects: list[SceneObject], contents=None) -> None:
    """Furniture of the room's kind (or the given ``contents`` table), then things on top of it."""
    placer = _Placer(rng, room, doors, objects)
    wants = []
    for name, (lo, hi), p in ROOM_CONTENTS[room.type] if contents is None else contents:
        if rng.random() < p:
            wants += [name] * int(rng.integers(lo, hi + 1))
    order = {"wall": 0, "free": 1, "hang": 2, "ceiling": 3, "flat": 4}
    wants.sort(key=lambda n: (order[KINDS[n].mount], n == "chair"))
    tables = []
    for name in wants:
        obj = None
        if name == "chair" and tables and rng.random() < 0.8:
            obj = placer.try_place_around(name, tables[rng.integers(len(tables))])
        if obj is None:
            obj = placer.try_place(name)
        if obj is not None:
            objects.append(obj)
            if name in ("dining table", "coffee table"):
                tables.append(obj)
    # Things on top of other things.
    for k in range(len(objects)):
        o = objects[k]
        if o.region != room.index:
            continue
        for name, (supports, p) in ON_TOP.items():
            if o.name in supports and (name != "tv" or o.local_hi[2] < 1.2) and rng.random() < p:
                count = 2 if name == "pillow" and rng.random() < 0.5 else 1
                for _ in range(count):
                    top = placer.try_place_on(name, k)
                    if top is not None:
                        objects.append(top)


def _windows(rng, room: Room, doors: list[Door], bounds: tuple, objects: list[SceneObject]) -> None:
    placer = _Placer(rng, room, doors, objects)
    (X0, Y0), (X1, Y1) = bounds
    for axis, line, a0, a1, normal in _sides(room):
        exterior = abs(line - (X0, Y0)[axis]) < 1e-9 or abs(line - (X1, Y1)[axis]) < 1e-9
        if not exterior or rng.random() > 0.8:
            continue
        parts = KINDS["window"].build(rng)
        lo, hi = local_extent(parts)
        half_w = (hi[0] - lo[0]) / 2
        if a1 - a0 < 2 * half_w + 0.6:  # a wall too short for this window (small rooms of the large houses)
            continue
        for _ in range(20):
            along = rng.uniform(a0 + half_w + 0.3, a1 - half_w - 0.3)
            xy = (np.array([line, along]) if axis == 0 else np.array([along, line])) + normal * (
                WALL_HALF + 0.01 - lo[1]
            )
            z = rng.uniform(*KINDS["window"].hang_height)
            obj = _object("window", room.index, parts, _yaw_facing(normal), [*xy, z], rng)
            obj.zrange = (z - 0.05, z + hi[2] + 0.05)
            if placer.free(obj):
                objects.append(obj)
                if rng.random() < 0.4:
                    curtain = KINDS["curtain"].build(rng)
                    clo, chi = local_extent(curtain)
                    side = np.array([normal[1], -normal[0]]) * (half_w + 0.25) * rng.choice([-1, 1])
                    cxy = xy + side + normal * 0.02
                    cobj = _object("curtain", room.index, curtain, _yaw_facing(normal), [*cxy, 0.05], rng)
                    if placer.free(cobj):
                        objects.append(cobj)
                break


def _viewpoints(
    rng,
    rooms: list[Room],
    doors: list[Door],
    objects: list[SceneObject],
    spacing: float,
    fixed=(),
    clearance=(0.55, 0.4),
    refill: float | None = None,
):
    """Camera positions in free space: the ``fixed`` ones (xy, room) first (on a staircase), then one on each side
    of every door, then a Poisson-disk fill per room, ``clearance`` (wall, furniture) metres from the walls and
    the furniture. ``refill`` (a fraction of ``spacing``): a second fill at that closer spacing closes the gaps of
    up to twice the spacing that a random-order fill leaves, as a scan operator would (no gap wider than
    2 * refill * spacing remains)."""
    points, owners = [np.asarray(p, dtype=np.float64) for p, _ in fixed], [r for _, r in fixed]
    blocked = {r.index: [] for r in rooms}
    for o in objects:
        if o.footprint is not None and o.zrange[0] < 1.8 and o.name not in ("door", "window", "picture", "mirror"):
            blocked[o.region].append(o.footprint.buffer(clearance[1]))
    free = {}
    for r in rooms:
        inner = shapely_box(*(r.lo + WALL_HALF + clearance[0]), *(r.hi - WALL_HALF - clearance[0]))
        free[r.index] = inner.difference(unary_union(blocked[r.index])) if blocked[r.index] else inner
    # Framed doors first: their two points are the only way through a 0.9 m opening; an open passage is wide
    # enough to cross diagonally, so its points give way to a door's nearby.
    for d in sorted(doors, key=lambda d: not d.frame):
        for room_index, sign in ((d.rooms[0], -1.0), (d.rooms[1], 1.0)):
            p = (
                np.array([d.line + sign * 0.75, d.center])
                if d.axis == 0
                else np.array([d.center, d.line + sign * 0.75])
            )
            if free[room_index].contains(Point(p)) and all(np.linalg.norm(p - q) > 1.0 for q in points):
                points.append(p)
                owners.append(room_index)
    grids = {}
    for r in rooms:
        region = free[r.index]
        if region.is_empty:
            continue
        xs = np.arange(r.lo[0], r.hi[0], 0.2)
        ys = np.arange(r.lo[1], r.hi[1], 0.2)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
        grid = grid + rng.uniform(-0.08, 0.08, grid.shape)
        grid = grids[r.index] = grid[shapely.contains_xy(region, grid[:, 0], grid[:, 1])]
        for p in grid[rng.permutation(len(grid))]:
            if all(np.linalg.norm(p - q) >= spacing for q in points):
                points.append(p)
                owners.append(r.index)
    if refill is not None:
        for index, grid in grids.items():
            for p in grid:  # in grid order: fills a gap from one end, not at a random point of it
                if all(np.linalg.norm(p - q) >= refill * spacing for q in points):
                    points.append(p)
                    owners.append(index)
    heights = rng.uniform(1.45, 1.6, len(points))
    xyz = np.c_[np.array(points).reshape(-1, 2), heights]
    return xyz, owners, heights


def generate_layout(rng: np.random.Generator, viewpoint_spacing: float = 1.7) -> Layout:
    """Lay out one house. All 17 Matterport3D^2 classes are present (the layout is redrawn until they are)."""
    needed = set(class_by_mpcat40())
    for _ in range(50):
        rooms, xs, ys = _room_grid(rng)
        doors = _doors(rng, rooms, len(xs) - 1)
        objects: list[SceneObject] = []
        for room in rooms:
            objects += _structure(rng, room, doors)
        bounds = ((xs[0], ys[0]), (xs[-1], ys[-1]))
        for room in rooms:
            _windows(rng, room, doors, bounds, objects)
        for room in rooms:
            _furnish(rng, room, doors, objects)
        present = {KINDS[o.name].mpcat40 for o in objects if o.name in KINDS}
        if needed <= present:
            break
    else:
        raise RuntimeError("could not lay out a house holding all 17 classes")
    xyz, owners, heights = _viewpoints(rng, rooms, doors, objects, viewpoint_spacing)
    layout = Layout(rooms, doors, objects, xyz, owners, heights)
    # A few objects are listed in the .house but have no faces, as happens in real scans.
    if rng.random() < 0.5:
        candidates = [k for k, o in enumerate(objects) if o.name == "picture"]
        if candidates:
            objects[candidates[rng.integers(len(candidates))]].face_less = True
    _move_to_world(rng, layout)
    return layout


def _move_to_world(rng, layout: Layout) -> None:
    """Turn the house about +z by a random angle and translate it (floor height included)."""
    yaw = float(rng.uniform(0, 2 * np.pi))
    shift = np.r_[rng.uniform(-20, 20, 2), rng.uniform(-2, 2)]
    R = rotation_z(yaw)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, shift
    layout.transform = T
    for o in layout.objects:
        o.parts = [Part(p.vertices @ R.T + shift, p.faces, p.color) for p in o.parts]
        o.position = R @ o.position + shift
        o.yaw += yaw
    layout.viewpoints = layout.viewpoints @ R.T + shift
