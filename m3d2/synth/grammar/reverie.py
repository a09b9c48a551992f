"""REVERIE phrasings for a target object: short ones (the target, its room, a verb) and long ones that add the
route (the start room, a landmark passed or a room crossed, the stairs)."""

from __future__ import annotations

import numpy as np

from m3d2.annotations import class_by_mpcat40
from m3d2.synth.catalog import KINDS
from m3d2.synth.grammar.lexicon import EXTRA_VERBS, FLOORS, GENERIC_VERBS, RELATIONS, indefinite, verb_it
from m3d2.synth.grammar.mentions import Mentions
from m3d2.synth.grammar.route import Route
from m3d2.synth.instructions import VERBS


def write_reverie(m: Mentions, path: list[int], obj: int) -> tuple[list[str], list[str]]:
    """Three short instructions naming the target with its room and what singles it out there, and three long
    ones that add the route (the start room, a landmark passed or a room crossed, the stairs)."""
    g, ref, h = m.g, m.ref, m.h
    route = m.route = Route(h, path, None, ref)
    m.relative, room = False, h.object_rooms[obj]
    cls = class_by_mpcat40().get(KINDS[h.object_names[obj]].mpcat40) if h.object_names[obj] in KINDS else None
    verbs = VERBS.get(cls.name, []) + EXTRA_VERBS.get(cls.name, []) if cls else GENERIC_VERBS
    templates, rooms = ref.objects(obj), [g(r) for r in ref.rooms(room)]
    if not rooms and ref.objects(obj, False):  # an object unique in the house lets its room go by its type
        templates, rooms = ref.objects(obj, False), [f"the {w}" for w in ref.room_words(room)]
    targets = [g(t) for t in templates] or on_arrival(m, route, obj) or [ref.fallback(obj)]
    slots = {
        "verb": verbs,
        "verb_it": [verb_it(v) for v in verbs],
        "target": targets,
        "a_target": [indefinite(g(t)) for t in templates if not any(r in t for r in RELATIONS)],
        "room": rooms or m.on_route(room),
        "level": [f"on {f}" for f in FLOORS.get(ref.levels[room], [])] if len(set(ref.levels)) > 1 else None,
    }
    short = m.distinct(lambda: g("<short>", **slots))
    climb = sum(route.level_change(j) for j in range(1, len(path)))
    m.relative = True
    out = next((j for j, r in enumerate(route.rooms) if r != route.rooms[0]), len(path))
    beyond = {e for e in range(out, len(path) - 1) if route.rooms[e + 1] == route.rooms[e]}  # once out of the start
    route_slots = {
        "start": [g(r) for r in ref.rooms(route.rooms[0])],
        "landmark": [m.seen(p.obj) for p in route.passes if p.obj != obj and p.edge in beyond][:3],
        "via": [m.room(r) for r in dict.fromkeys(route.rooms[1:]) if r not in (route.rooms[0], room)],
        "stairs": [g("<up>" if climb > 0 else "<down_stairs>", floor=ref.floor(room))] if climb else None,
    }
    long = m.distinct(lambda: g("<long>", **slots, **route_slots))
    return short, long


def on_arrival(m: Mentions, route: Route, obj: int) -> list[str]:
    """'the chair on your left as you arrive': where the last walking direction tells the target from the
    others of its kind in its room."""
    h, ref = m.h, m.ref
    surface = ref.surfaces[obj][0]
    hd, here = route.headings[-1], h.positions[route.path[-1], :2]

    def side(k: int) -> float:
        return float((ref.xy[k] - here) @ [np.cos(hd), -np.sin(hd)])

    rivals = [k for k in ref.matches(surface, h.object_rooms[obj]) if k != obj]
    out = []
    mine = side(obj)
    if abs(mine) >= 0.4 and all(side(k) * mine < 0 and abs(side(k)) >= 0.4 for k in rivals):
        where = "right" if mine > 0 else "left"
        out += [f"the {surface} on your {where} as you arrive", f"the {surface} to your {where} when you get there"]
    d = np.linalg.norm(ref.xy[[obj, *rivals]] - here, axis=1)
    if len(d) > 1 and d[0] + 0.5 < d[1:].min():
        out += [f"the {surface} closest to where you stop", f"the {surface} nearest to you when you arrive"]
    return out
