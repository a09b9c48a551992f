"""The closing clause of an R2R instruction: where to stop, from what is true at the goal."""

from __future__ import annotations

import numpy as np

from m3d2.synth.grammar.lexicon import ORDINALS, head_noun
from m3d2.synth.grammar.mentions import Mentions
from m3d2.synth.grammar.route import GOAL_REACH, Route


def stop_clause(m: Mentions, route: Route, sentence: bool = False) -> str:
    """The closing sentence: where to stop, from what is true at the goal (the object nearest to it and where
    it is relative to the last walking direction, a count, the room, a doorway, the middle of the room)."""
    h, g, ref = m.h, m.g, m.ref
    goal, room = route.path[-1], route.rooms[-1]
    here = h.positions[goal, :2]
    slots: dict = {"room": m.room(room)}
    if route.rooms[-2] != room:
        slots["entered"] = slots["room"]
    doors = [k for k, n in enumerate(h.object_names) if n == "door"]
    if doors and np.min(np.linalg.norm(ref.xy[doors] - here, axis=1)) < 0.9:
        slots["doorway"] = slots["room"]
    floor = ref.floors.get(room)
    if floor is not None and h.object_sizes is not None:
        if np.linalg.norm(ref.xy[floor] - here) < 0.25 * min(h.object_sizes[floor][:2]):
            slots["middle"] = slots["room"]
    obj = m.goal_object(route)
    slots["target"] = slots["room"]
    if obj is not None:
        names = m.obj(obj)
        placed_only = not ref.objects(obj)  # 'the chair' is clear only as 'on your left', 'in front of you'
        if placed_only:
            names = m.seen(obj)
        hd = route.headings[-1]
        rel = ref.xy[obj] - here
        t, lat = float(rel @ [np.sin(hd), np.cos(hd)]), float(rel @ [np.cos(hd), -np.sin(hd)])
        if not placed_only:
            slots["near"] = slots["target"] = names
        if np.hypot(t, lat) < 1.6 and not placed_only:
            slots["beside"] = names
        if t > 0.3 and abs(lat) < 0.7 * t:
            slots["ahead"] = names
        elif abs(lat) > 0.4 and abs(t) < abs(lat):
            slots["side_obj"], slots["side"] = names, "right" if lat > 0 else "left"
        elif t < -0.3 and obj in {p.obj for p in route.passes}:
            slots["behind"] = names
        slots["count_obj"] = stop_count(m, route, obj, t, lat)
    return g("<final_sentence>" if sentence else "<final>", **slots)


def stop_count(m: Mentions, route: Route, obj: int, t: float, lat: float) -> str | None:
    """'the second door on your left' where the goal is beside the n-th object of its class on that side."""
    if not (abs(t) < GOAL_REACH and 0.4 < abs(lat) < 2.0) or obj in {p.obj for p in route.passes}:
        return None
    side = "right" if lat > 0 else "left"
    surface = head_noun(m.h.object_names[obj])
    if not route.countable(surface) or set(m.ref.matches(surface)) & route.at_goal - {obj}:
        return None
    n = len(route.side_passes(surface, side)) + 1
    if not 2 <= n <= len(ORDINALS):
        return None
    return f"the {ORDINALS[n - 1]} {surface} {m.g('<on_side>', side=side)}"
