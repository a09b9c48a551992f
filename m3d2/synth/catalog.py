"""The object kinds of the procedural world: how each is built from parts, its category and how it is placed.

Each builder takes a random generator and returns parts in the object-local frame: footprint centred on
x = y = 0, resting on z = 0, front facing +y (the back of wall-standing objects is at -y). Objects are
made of several parts (a chair has legs, a seat and a back) so that their boxes are not just one
primitive, and have one albedo per part.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from m3d2.synth.parts import Part, box, cylinder, sphere

# mpcat40 names by index (the Matterport3D mpcat40 table).
MPCAT40_NAMES = {
    0: "void",
    1: "wall",
    2: "floor",
    3: "chair",
    4: "door",
    5: "table",
    6: "picture",
    7: "cabinet",
    8: "cushion",
    9: "window",
    10: "sofa",
    11: "bed",
    12: "curtain",
    13: "chest_of_drawers",
    14: "plant",
    15: "sink",
    16: "stairs",
    17: "ceiling",
    18: "toilet",
    19: "stool",
    20: "towel",
    21: "mirror",
    22: "tv_monitor",
    23: "shower",
    24: "column",
    25: "bathtub",
    26: "counter",
    27: "fireplace",
    28: "lighting",
    29: "beam",
    30: "railing",
    31: "shelving",
    32: "blinds",
    33: "gym_equipment",
    34: "seating",
    35: "board_panel",
    36: "furniture",
    37: "appliances",
    38: "clothes",
    39: "objects",
    40: "misc",
    41: "unlabeled",
}

Builder = Callable[[np.random.Generator], list[Part]]


@dataclass(frozen=True)
class Kind:
    """An object kind: ``name`` is its category mapping name (C line), ``mount`` how it is placed:
    ``free`` (anywhere on the floor, any yaw), ``wall`` (back against a wall, on the floor),
    ``hang`` (on a wall, above the floor), ``ceiling``, ``on`` (on top of another object), ``flat``
    (on the floor under other objects, e.g. a rug), ``door`` (around a door opening)."""

    name: str
    mpcat40: int
    build: Builder
    mount: str
    hang_height: tuple[float, float] = (0.0, 0.0)

    @property
    def mpcat40_name(self) -> str:
        return MPCAT40_NAMES[self.mpcat40]


def _jitter(rng, rgb, amount=0.08) -> np.ndarray:
    return np.clip(np.asarray(rgb, dtype=np.float64) + rng.uniform(-amount, amount, 3), 0.02, 0.98)


WOODS = [(0.55, 0.36, 0.2), (0.7, 0.52, 0.32), (0.35, 0.22, 0.12), (0.82, 0.7, 0.52)]
FABRICS = [(0.62, 0.15, 0.15), (0.2, 0.32, 0.6), (0.25, 0.5, 0.3), (0.55, 0.55, 0.58), (0.8, 0.68, 0.3)]
WHITES = [(0.9, 0.9, 0.88), (0.78, 0.8, 0.82)]
METALS = [(0.3, 0.3, 0.33), (0.6, 0.6, 0.62)]


def _pick(rng, palette) -> np.ndarray:
    return _jitter(rng, palette[rng.integers(len(palette))])


def _legs(w, d, h, inset, t, color) -> list[Part]:
    xs, ys = w / 2 - inset - t / 2, d / 2 - inset - t / 2
    return [box([t, t, h], [sx * xs, sy * ys, h / 2], color) for sx in (-1, 1) for sy in (-1, 1)]


def chair(rng) -> list[Part]:
    w, d, sh = rng.uniform(0.42, 0.52), rng.uniform(0.42, 0.52), rng.uniform(0.43, 0.48)
    wood, seat = _pick(rng, WOODS), _pick(rng, FABRICS)
    back_h = rng.uniform(0.38, 0.5)
    return [
        *_legs(w, d, sh - 0.05, 0.02, 0.04, wood),
        box([w, d, 0.05], [0, 0, sh - 0.025], seat),
        box([w, 0.05, back_h], [0, -d / 2 + 0.025, sh + back_h / 2], wood),
    ]


def office_chair(rng) -> list[Part]:
    w, sh = rng.uniform(0.5, 0.6), rng.uniform(0.45, 0.5)
    dark, fabric = _pick(rng, METALS), _pick(rng, FABRICS)
    return [
        box([w, w, 0.05], [0, 0, 0.025], dark),
        cylinder(0.03, sh - 0.1, [0, 0, 0.05], dark, sections=8),
        box([w, w * 0.95, 0.08], [0, 0, sh - 0.04], fabric),
        box([w * 0.9, 0.06, 0.5], [0, -w * 0.45, sh + 0.3], fabric),
    ]


def table(rng, size=((1.2, 1.8), (0.8, 1.0)), height=(0.72, 0.76)) -> list[Part]:
    w, d, h = rng.uniform(*size[0]), rng.uniform(*size[1]), rng.uniform(*height)
    wood = _pick(rng, WOODS)
    return [box([w, d, 0.04], [0, 0, h - 0.02], wood), *_legs(w, d, h - 0.04, 0.05, 0.06, _jitter(rng, wood, 0.05))]


def coffee_table(rng) -> list[Part]:
    return table(rng, size=((0.9, 1.2), (0.5, 0.65)), height=(0.4, 0.46))


def desk(rng) -> list[Part]:
    w, d, h = rng.uniform(1.1, 1.5), rng.uniform(0.6, 0.7), rng.uniform(0.72, 0.76)
    wood = _pick(rng, WOODS)
    return [
        box([w, d, 0.04], [0, 0, h - 0.02], wood),
        box([0.04, d, h - 0.04], [-w / 2 + 0.02, 0, (h - 0.04) / 2], wood),
        box([0.04, d, h - 0.04], [w / 2 - 0.02, 0, (h - 0.04) / 2], wood),
        box([w - 0.08, 0.02, 0.4], [0, -d / 2 + 0.03, h - 0.24], _jitter(rng, wood, 0.05)),
    ]


def sofa(rng) -> list[Part]:
    w, d = rng.uniform(1.8, 2.4), rng.uniform(0.85, 0.95)
    fabric = _pick(rng, FABRICS)
    arm = 0.18
    return [
        box([w, d, 0.42], [0, 0, 0.21], fabric),
        box([w, 0.2, 0.45], [0, -d / 2 + 0.1, 0.42 + 0.225], _jitter(rng, fabric, 0.05)),
        box([arm, d, 0.22], [-w / 2 + arm / 2, 0, 0.42 + 0.11], _jitter(rng, fabric, 0.05)),
        box([arm, d, 0.22], [w / 2 - arm / 2, 0, 0.42 + 0.11], _jitter(rng, fabric, 0.05)),
    ]


def bed(rng) -> list[Part]:
    w, l = rng.uniform(1.4, 1.8), rng.uniform(2.0, 2.1)
    wood, sheet = _pick(rng, WOODS), _pick(rng, WHITES + FABRICS)
    return [
        box([w, l, 0.3], [0, 0.03, 0.15], wood),
        box([w - 0.06, l - 0.1, 0.22], [0, 0.05, 0.41], sheet),
        box([w + 0.04, 0.06, 1.0], [0, -l / 2, 0.5], _jitter(rng, wood, 0.05)),
    ]


def cabinet(rng) -> list[Part]:
    w, d, h = rng.uniform(0.6, 1.2), rng.uniform(0.4, 0.6), rng.choice([rng.uniform(0.8, 1.0), rng.uniform(1.6, 2.0)])
    body = _pick(rng, WOODS + WHITES)
    front = _jitter(rng, body, 0.06)
    parts = [box([w, d, h], [0, 0, h / 2], body)]
    for sx in (-1, 1):
        parts.append(box([w / 2 - 0.03, 0.02, h - 0.08], [sx * w / 4, d / 2 + 0.01, h / 2], front))
        parts.append(box([0.02, 0.03, 0.12], [sx * 0.05, d / 2 + 0.035, h * 0.55], _pick(rng, METALS)))
    return parts


def chest_of_drawers(rng) -> list[Part]:
    w, d, h = rng.uniform(0.8, 1.2), rng.uniform(0.45, 0.5), rng.uniform(0.8, 1.1)
    body = _pick(rng, WOODS)
    n = int(rng.integers(3, 5))
    dh = (h - 0.1) / n
    parts = [
        box([w, d, 0.08], [0, 0, 0.04], _jitter(rng, body, 0.04)),
        box([w, d, h - 0.08], [0, 0, 0.04 + (h - 0.08) / 2], body),
    ]
    for i in range(n):
        z = 0.1 + dh * (i + 0.5)
        parts.append(box([w - 0.06, 0.02, dh - 0.03], [0, d / 2 + 0.01, z], _jitter(rng, body, 0.1)))
    return parts


def cushion(rng) -> list[Part]:
    s = rng.uniform(0.35, 0.45)
    color = _pick(rng, FABRICS)
    return [
        box([s, rng.uniform(0.12, 0.16), s], [0, 0, s / 2], color),
        sphere(0.06, [0, 0.08, s / 2], _jitter(rng, color), 0),
    ]


def picture(rng) -> list[Part]:
    w, h = rng.uniform(0.4, 1.0), rng.uniform(0.3, 0.8)
    frame, canvas = _pick(rng, WOODS + METALS), _pick(rng, FABRICS)
    return [box([w, 0.03, h], [0, 0, h / 2], frame), box([w - 0.08, 0.01, h - 0.08], [0, 0.02, h / 2], canvas)]


def window(rng) -> list[Part]:
    w, h = rng.uniform(0.8, 1.5), rng.uniform(1.0, 1.4)
    frame, glass = _pick(rng, WHITES), np.array([0.55, 0.75, 0.95])
    t = 0.06
    return [
        box([w, 0.02, h], [0, -0.01, h / 2], glass),
        box([w, t, 0.06], [0, 0, 0.03], frame),
        box([w, t, 0.06], [0, 0, h - 0.03], frame),
        box([0.06, t, h - 0.12], [-w / 2 + 0.03, 0, h / 2], frame),
        box([0.06, t, h - 0.12], [w / 2 - 0.03, 0, h / 2], frame),
        box([0.04, t, h - 0.12], [0, 0, h / 2], frame),
    ]


def door_frame(rng, width=0.9, height=2.1, depth=0.16) -> list[Part]:
    """A door frame around an opening of ``width`` x ``height`` in a wall ``depth`` thick (centred on y=0)."""
    color = _pick(rng, WOODS + WHITES)
    j = 0.07
    return [
        box([j, depth, height], [-(width + j) / 2, 0, height / 2], color),
        box([j, depth, height], [(width + j) / 2, 0, height / 2], color),
        box([width + 2 * j, depth, 0.08], [0, 0, height + 0.04], color),
    ]


def plant(rng) -> list[Part]:
    r, ph = rng.uniform(0.12, 0.2), rng.uniform(0.25, 0.4)
    fr = rng.uniform(0.25, 0.4)
    green = _jitter(rng, (0.2, 0.55, 0.2), 0.1)
    return [
        cylinder(r, ph, [0, 0, 0], _pick(rng, [(0.7, 0.35, 0.2), (0.3, 0.3, 0.3), (0.85, 0.85, 0.8)])),
        cylinder(0.02, 0.3, [0, 0, ph], _jitter(rng, (0.35, 0.25, 0.1)), sections=6),
        sphere(fr, [0, 0, ph + 0.25 + fr], green, subdivisions=1, squash=1.3),
    ]


def small_plant(rng) -> list[Part]:
    green = _jitter(rng, (0.25, 0.6, 0.25), 0.1)
    return [cylinder(0.07, 0.12, [0, 0, 0], _pick(rng, WHITES)), sphere(0.14, [0, 0, 0.24], green, squash=1.2)]


def sink(rng) -> list[Part]:
    white, metal = _pick(rng, WHITES), _pick(rng, METALS)
    w, d = rng.uniform(0.5, 0.6), rng.uniform(0.4, 0.48)
    return [
        cylinder(0.09, 0.7, [0, -0.05, 0], white),
        box([w, d, 0.18], [0, 0, 0.79], white),
        box([0.04, 0.04, 0.2], [0, -d / 2 + 0.04, 0.98], metal),
    ]


def kitchen_sink(rng) -> list[Part]:
    metal = _pick(rng, METALS)
    w, d = rng.uniform(0.6, 0.8), rng.uniform(0.45, 0.5)
    return [box([w, d, 0.06], [0, 0, 0.03], metal), box([0.04, 0.04, 0.25], [0, -d / 2 + 0.03, 0.06 + 0.125], metal)]


def toilet(rng) -> list[Part]:
    white = _pick(rng, WHITES)
    return [
        box([0.38, 0.45, 0.38], [0, 0.05, 0.19], white),
        box([0.42, 0.5, 0.05], [0, 0.07, 0.405], _jitter(rng, white, 0.04)),
        box([0.46, 0.2, 0.42], [0, -0.25, 0.55], white),
    ]


def tv(rng) -> list[Part]:
    w = rng.uniform(0.8, 1.3)
    h = w * 0.58
    black = _jitter(rng, (0.08, 0.08, 0.1), 0.03)
    return [
        box([0.3, 0.22, 0.02], [0, 0, 0.01], black),
        box([0.06, 0.04, 0.12], [0, 0, 0.08], black),
        box([w, 0.05, h], [0, 0, 0.14 + h / 2], black),
        box([w - 0.04, 0.01, h - 0.04], [0, 0.03, 0.14 + h / 2], _jitter(rng, (0.15, 0.2, 0.3), 0.05)),
    ]


def monitor(rng) -> list[Part]:
    w = rng.uniform(0.5, 0.65)
    h = w * 0.6
    black = _jitter(rng, (0.1, 0.1, 0.12), 0.03)
    return [
        box([0.22, 0.18, 0.02], [0, 0, 0.01], black),
        box([0.05, 0.03, 0.12], [0, 0, 0.08], black),
        box([w, 0.04, h], [0, 0, 0.14 + h / 2], black),
    ]


def floor_lamp(rng) -> list[Part]:
    h = rng.uniform(1.45, 1.7)
    metal, shade = _pick(rng, METALS), _pick(rng, WHITES + [(0.9, 0.8, 0.55)])
    r = rng.uniform(0.18, 0.24)
    return [
        cylinder(0.15, 0.03, [0, 0, 0], metal),
        cylinder(0.015, h - 0.3, [0, 0, 0.03], metal, sections=6),
        cylinder(r, 0.3, [0, 0, h - 0.3], shade),
    ]


def table_lamp(rng) -> list[Part]:
    shade = _pick(rng, WHITES + [(0.9, 0.8, 0.55)])
    return [
        cylinder(0.08, 0.03, [0, 0, 0], _pick(rng, METALS)),
        cylinder(0.015, 0.25, [0, 0, 0.03], (0.3, 0.3, 0.3), 6),
        cylinder(0.13, 0.2, [0, 0, 0.26], shade),
    ]


def ceiling_lamp(rng) -> list[Part]:
    """Hangs down from z = 0 (the ceiling) to negative z."""
    shade = _pick(rng, WHITES + [(0.9, 0.8, 0.55)])
    r, drop = rng.uniform(0.2, 0.3), rng.uniform(0.4, 0.6)
    return [
        cylinder(0.01, drop, [0, 0, -drop], (0.2, 0.2, 0.2), 6),
        cylinder(r, 0.2, [0, 0, -drop - 0.2], shade),
        box([0.12, 0.12, 0.03], [0, 0, -0.015], _pick(rng, WHITES)),
    ]


def shelving(rng) -> list[Part]:
    w, d, h = rng.uniform(0.8, 1.2), rng.uniform(0.3, 0.38), rng.uniform(1.2, 2.0)
    wood = _pick(rng, WOODS + WHITES)
    n = int(rng.integers(4, 6))
    parts = [
        box([0.03, d, h], [-w / 2 + 0.015, 0, h / 2], wood),
        box([0.03, d, h], [w / 2 - 0.015, 0, h / 2], wood),
        box([w, 0.02, h], [0, -d / 2 + 0.01, h / 2], _jitter(rng, wood, 0.05)),
    ]
    for i in range(n):
        parts.append(box([w - 0.06, d, 0.025], [0, 0, 0.05 + i * (h - 0.08) / (n - 1)], wood))
    for i in range(n - 1):  # books
        z = 0.06 + i * (h - 0.08) / (n - 1)
        bw = rng.uniform(0.2, w - 0.15)
        parts.append(
            box(
                [bw, d * 0.7, 0.2],
                [rng.uniform(-(w - bw) / 2 + 0.05, (w - bw) / 2 - 0.05), 0, z + 0.11],
                _pick(rng, FABRICS),
            )
        )
    return parts


def fridge(rng) -> list[Part]:
    w, d, h = rng.uniform(0.6, 0.8), rng.uniform(0.65, 0.75), rng.uniform(1.7, 1.9)
    body = _pick(rng, WHITES + METALS)
    return [
        box([w, d, h], [0, 0, h / 2], body),
        box([w - 0.02, 0.03, h * 0.62], [0, d / 2 + 0.015, h * 0.68], _jitter(rng, body, 0.04)),
        box([0.03, 0.04, 0.4], [w / 2 - 0.08, d / 2 + 0.05, h * 0.6], _pick(rng, METALS)),
    ]


def oven(rng) -> list[Part]:
    w = rng.uniform(0.58, 0.62)
    body = _pick(rng, WHITES + METALS)
    parts = [box([w, 0.6, 0.88], [0, 0, 0.44], body), box([w - 0.1, 0.02, 0.4], [0, 0.31, 0.4], (0.1, 0.1, 0.1))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(cylinder(0.08, 0.02, [sx * w / 4, sy * 0.14, 0.88], (0.15, 0.15, 0.15)))
    return parts


def counter(rng) -> list[Part]:
    w = rng.uniform(1.2, 2.0)
    body, top = _pick(rng, WOODS + WHITES), _pick(rng, METALS + WHITES)
    return [box([w, 0.6, 0.86], [0, 0, 0.43], body), box([w + 0.02, 0.64, 0.04], [0, 0.02, 0.88], top)]


def curtain(rng) -> list[Part]:
    h = rng.uniform(1.9, 2.3)
    c = _pick(rng, FABRICS)
    return [
        box([rng.uniform(0.3, 0.5), 0.06, h], [0, 0, h / 2], c),
        box([0.04, 0.04, 0.04], [0, 0, h + 0.02], (0.3, 0.3, 0.3)),
    ]


def stool(rng) -> list[Part]:
    h = rng.uniform(0.45, 0.65)
    wood = _pick(rng, WOODS)
    return [cylinder(0.17, 0.04, [0, 0, h - 0.04], wood), *_legs(0.28, 0.28, h - 0.04, 0.0, 0.03, wood)]


def mirror(rng) -> list[Part]:
    w, h = rng.uniform(0.4, 0.7), rng.uniform(0.6, 0.9)
    return [
        box([w, 0.02, h], [0, 0, h / 2], (0.75, 0.8, 0.85)),
        box([w + 0.04, 0.01, h + 0.04], [0, -0.015, h / 2], _pick(rng, METALS)),
    ]


def rug(rng) -> list[Part]:
    return [box([rng.uniform(1.4, 2.2), rng.uniform(1.0, 1.6), 0.01], [0, 0, 0.005], _pick(rng, FABRICS))]


def storage_box(rng) -> list[Part]:
    s = rng.uniform(0.3, 0.5, 3) * [1, 1, 0.8]
    return [
        box(s, [0, 0, s[2] / 2], _pick(rng, WOODS)),
        box([s[0] + 0.02, s[1] + 0.02, 0.03], [0, 0, s[2]], _pick(rng, WOODS)),
    ]


def washing_machine(rng) -> list[Part]:
    w = rng.uniform(0.58, 0.62)
    body = _pick(rng, WHITES + METALS)
    return [
        box([w, 0.6, 0.85], [0, 0, 0.425], body),
        box([0.38, 0.03, 0.38], [0, 0.31, 0.42], (0.2, 0.22, 0.25)),
        box([w, 0.04, 0.1], [0, 0.28, 0.8], _jitter(rng, body, 0.05)),
    ]


def stairs(run: float, width: float, rise: float, steps: int, color) -> list[Part]:
    """A solid straight staircase climbing along local +x: ``steps`` risers of ``rise / steps``, ``steps - 1``
    treads over ``run`` metres (the last riser meets the upper floor), centred on x = y = 0."""
    r, t = rise / steps, run / (steps - 1)
    return [
        box([t, width, (i + 1) * r], [-run / 2 + (i + 0.5) * t, 0, (i + 1) * r / 2], color) for i in range(steps - 1)
    ]


def railing(length: float, width: float, color, closed_end: float = -1.0, height: float = 0.95) -> list[Part]:
    """A solid balustrade round a stair opening of ``length`` (x) by ``width`` (y), centred on x = y = 0: along its
    +y side and across its end on the ``closed_end`` (-1 or +1) side of x; the other end is where the stairs
    arrive."""
    t = 0.05
    return [
        box([length, t, height], [0, width / 2 - t / 2, height / 2], color),
        box([t, width, height], [closed_end * (length / 2 - t / 2), 0, height / 2], color),
    ]


# Kinds only the large (benchmark) houses use: their C lines are written only when a house has one, so that the
# default world's .house files stay as they were.
EXTRA_KINDS = ("washing machine",)

KINDS: dict[str, Kind] = {
    k.name: k
    for k in [
        Kind("chair", 3, chair, "free"),
        Kind("office chair", 3, office_chair, "free"),
        Kind("dining table", 5, table, "free"),
        Kind("coffee table", 5, coffee_table, "free"),
        Kind("desk", 5, desk, "wall"),
        Kind("sofa", 10, sofa, "wall"),
        Kind("bed", 11, bed, "wall"),
        Kind("cabinet", 7, cabinet, "wall"),
        Kind("kitchen cabinet", 7, cabinet, "wall"),
        Kind("dresser", 13, chest_of_drawers, "wall"),
        Kind("pillow", 8, cushion, "on"),
        Kind("picture", 6, picture, "hang", (1.1, 1.5)),
        Kind("window", 9, window, "hang", (0.85, 1.0)),
        Kind("door", 4, door_frame, "door"),
        Kind("plant", 14, plant, "free"),
        Kind("potted plant", 14, small_plant, "on"),
        Kind("sink", 15, sink, "wall"),
        Kind("kitchen sink", 15, kitchen_sink, "on"),
        Kind("toilet", 18, toilet, "wall"),
        Kind("tv", 22, tv, "on"),
        Kind("computer monitor", 22, monitor, "on"),
        Kind("floor lamp", 28, floor_lamp, "free"),
        Kind("table lamp", 28, table_lamp, "on"),
        Kind("ceiling lamp", 28, ceiling_lamp, "ceiling"),
        Kind("bookshelf", 31, shelving, "wall"),
        Kind("refrigerator", 37, fridge, "wall"),
        Kind("stove", 37, oven, "wall"),
        Kind("kitchen counter", 26, counter, "wall"),
        Kind("curtain", 12, curtain, "hang", (0.05, 0.1)),
        Kind("stool", 19, stool, "free"),
        Kind("mirror", 21, mirror, "hang", (1.1, 1.3)),
        Kind("rug", 40, rug, "flat"),
        Kind("box", 39, storage_box, "free"),
        Kind("washing machine", 37, washing_machine, "wall"),
    ]
}

# Structural categories (not built by a Kind): name -> mpcat40.
STRUCTURE = {"wall": 1, "floor": 2, "ceiling": 17}
# Structure of two-level houses (placed by the floor plan, not by a Kind), written only when present.
LEVEL_STRUCTURE = {"stairs": 16, "railing": 30}

# Which kinds a room type holds: (kind, how many (lo, hi), probability of appearing). Objects that go
# "on" something name their support: (kind, support kinds).
ROOM_CODES = {
    "bedroom": "b",
    "living room": "l",
    "kitchen": "k",
    "bathroom": "a",
    "dining room": "d",
    "office": "o",
    "hallway": "h",
    # The Matterport3D region labels of the rooms that only the large houses have.
    "closet": "c",
    "entryway": "e",
    "family room": "f",
    "laundry room": "j",
    "porch": "p",
    "stairs": "s",
}

ROOM_CONTENTS: dict[str, list[tuple[str, tuple[int, int], float]]] = {
    "bedroom": [
        ("bed", (1, 1), 1.0),
        ("dresser", (1, 1), 0.9),
        ("cabinet", (1, 1), 0.6),
        ("chair", (1, 2), 0.6),
        ("floor lamp", (1, 1), 0.6),
        ("picture", (1, 2), 0.9),
        ("plant", (1, 1), 0.5),
        ("rug", (1, 1), 0.4),
        ("ceiling lamp", (1, 1), 0.7),
        ("curtain", (1, 1), 0.3),
        ("box", (1, 2), 0.4),
        ("stool", (1, 1), 0.2),
    ],
    "living room": [
        ("sofa", (1, 1), 1.0),
        ("coffee table", (1, 1), 0.9),
        ("chair", (1, 3), 0.9),
        ("cabinet", (1, 1), 0.8),
        ("bookshelf", (1, 1), 0.7),
        ("plant", (1, 2), 0.8),
        ("floor lamp", (1, 1), 0.7),
        ("picture", (1, 2), 0.9),
        ("rug", (1, 1), 0.5),
        ("ceiling lamp", (1, 1), 0.5),
        ("stool", (1, 1), 0.3),
        ("box", (1, 1), 0.3),
    ],
    "kitchen": [
        ("refrigerator", (1, 1), 1.0),
        ("stove", (1, 1), 0.9),
        ("kitchen counter", (1, 1), 1.0),
        ("kitchen cabinet", (1, 2), 0.9),
        ("dining table", (1, 1), 0.6),
        ("chair", (1, 3), 0.6),
        ("stool", (1, 2), 0.4),
        ("ceiling lamp", (1, 1), 0.8),
        ("plant", (1, 1), 0.4),
        ("box", (1, 1), 0.3),
    ],
    "bathroom": [
        ("toilet", (1, 1), 1.0),
        ("sink", (1, 1), 1.0),
        ("cabinet", (1, 1), 0.6),
        ("mirror", (1, 1), 0.7),
        ("picture", (1, 1), 0.4),
        ("ceiling lamp", (1, 1), 0.8),
        ("plant", (1, 1), 0.3),
        ("box", (1, 1), 0.3),
    ],
    "dining room": [
        ("dining table", (1, 1), 1.0),
        ("chair", (2, 5), 1.0),
        ("cabinet", (1, 1), 0.8),
        ("picture", (1, 2), 0.8),
        ("plant", (1, 2), 0.6),
        ("ceiling lamp", (1, 1), 0.9),
        ("bookshelf", (1, 1), 0.3),
    ],
    "office": [
        ("desk", (1, 1), 1.0),
        ("office chair", (1, 1), 1.0),
        ("bookshelf", (1, 2), 0.9),
        ("cabinet", (1, 1), 0.6),
        ("floor lamp", (1, 1), 0.5),
        ("plant", (1, 1), 0.5),
        ("picture", (1, 1), 0.6),
        ("chair", (1, 2), 0.5),
        ("ceiling lamp", (1, 1), 0.6),
        ("box", (1, 2), 0.4),
    ],
    "hallway": [
        ("picture", (1, 2), 0.9),
        ("plant", (1, 1), 0.6),
        ("cabinet", (1, 1), 0.5),
        ("bookshelf", (1, 1), 0.4),
        ("ceiling lamp", (1, 1), 0.8),
        ("box", (1, 1), 0.3),
        ("chair", (1, 1), 0.3),
    ],
    "closet": [
        ("cabinet", (1, 2), 0.8),
        ("bookshelf", (1, 1), 0.5),
        ("box", (1, 3), 0.9),
        ("ceiling lamp", (1, 1), 0.6),
        ("mirror", (1, 1), 0.3),
    ],
    "entryway": [
        ("cabinet", (1, 1), 0.7),
        ("mirror", (1, 1), 0.6),
        ("picture", (1, 2), 0.8),
        ("plant", (1, 2), 0.7),
        ("chair", (1, 1), 0.4),
        ("rug", (1, 1), 0.5),
        ("ceiling lamp", (1, 1), 0.9),
    ],
    "family room": [
        ("sofa", (1, 2), 1.0),
        ("coffee table", (1, 1), 0.7),
        ("cabinet", (1, 1), 0.9),
        ("chair", (1, 2), 0.6),
        ("bookshelf", (1, 2), 0.6),
        ("plant", (1, 2), 0.6),
        ("floor lamp", (1, 1), 0.6),
        ("picture", (1, 3), 0.8),
        ("rug", (1, 1), 0.5),
        ("ceiling lamp", (1, 1), 0.5),
    ],
    "laundry room": [
        ("washing machine", (1, 2), 1.0),
        ("sink", (1, 1), 0.6),
        ("kitchen cabinet", (1, 2), 0.8),
        ("bookshelf", (1, 1), 0.4),
        ("box", (1, 2), 0.7),
        ("ceiling lamp", (1, 1), 0.9),
    ],
    "porch": [
        ("chair", (2, 4), 1.0),
        ("coffee table", (1, 1), 0.6),
        ("plant", (2, 3), 0.9),
        ("stool", (1, 2), 0.4),
        ("ceiling lamp", (1, 1), 0.6),
    ],
    "stairs": [
        ("picture", (1, 2), 0.8),
        ("plant", (1, 1), 0.6),
        ("cabinet", (1, 1), 0.3),
        ("ceiling lamp", (1, 1), 0.5),
    ],
}

# Things placed on top of others: kind -> (support kinds, probability per support).
ON_TOP = {
    "pillow": (("sofa", "bed"), 0.9),
    "tv": (("cabinet",), 0.6),
    "computer monitor": (("desk",), 0.9),
    "table lamp": (("dresser", "desk", "cabinet"), 0.35),
    "potted plant": (("dining table", "coffee table", "dresser", "kitchen counter"), 0.35),
    "kitchen sink": (("kitchen counter",), 1.0),
}
