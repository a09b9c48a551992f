"""The clauses of a route-following instruction: a turn, where it happens, a landmark or a count passed, entering
a room (up or down the stairs), walking within one, the start orientation. Each draws its wording from the
instruction's :class:`~.mentions.Mentions` and is true of the :class:`~.route.Route`."""

from __future__ import annotations

import numpy as np

from m3d2.synth.grammar.expand import Grammar
from m3d2.synth.grammar.lexicon import (
    HALL_LIKE,
    LONG,
    NUMBERS,
    OBJECT_WORDS,
    ORDINALS,
    OVERHEAD,
    head_noun,
    indefinite,
    plural,
    words_for,
)
from m3d2.synth.grammar.mentions import Mentions
from m3d2.synth.grammar.route import Route, wrap_angle
from m3d2.synth.instructions import HouseTasks, heading_between


def distance_words(metres: float, g: Grammar) -> str:
    """'about three meters', 'roughly ten feet' ... for a walked distance; 'a few steps' under 1.5 m."""
    if metres < 1.5:
        return g("<briefly>")
    n, unit = g.pick(
        [
            (round(metres), "meters"),
            (round(metres), "metres"),
            (round(metres / 0.7), "steps"),
            (round(metres / 0.75), "paces"),
            (round(metres * 3.28 / 5) * 5, "feet"),
            (round(metres * 1.09), "yards"),
        ]
    )
    if unit in ("steps", "paces") and n in (6, 12) and g.chance(0.5):
        return f"{g('<about>')} {'half a dozen' if n == 6 else 'a dozen'} {unit}"
    return f"{g('<about>')} {NUMBERS[n] if n < len(NUMBERS) else n} {unit}"


def turn_words(g: Grammar, route: Route, edge: int, gerund: bool = False) -> str:
    """Words for the heading change at the start of an edge, true to its angle ('make a quarter turn' only
    near 90 degrees, 'make a sharp left' only beyond 105)."""
    kind, side = route.turns[edge]
    if gerund:
        return g(f"<ing_{'slight_' if kind == 'slight' else ''}{side}>" if side else f"<ing_{kind}>")
    a = abs(route.angles[edge])
    if kind == "turn":
        options = [f"<turn_{side}>"] * 5
        options += [f"<quarter_{side}>"] if 75 <= a <= 105 else [f"<sharp_{side}>"] if a > 105 else []
    elif kind == "slight":
        options = [f"<slight_{side}>"] * 6 + ([f"<exact_slight_{side}>"] if 38 <= a <= 52 else [])
    elif kind == "around" and a < 165:
        options = ["<around>"] * 4 + [f"<around_{'right' if route.angles[edge] > 0 else 'left'}>"]
    else:
        options = [f"<{kind}>"]
    return g(g.pick(options))


def passed_landmark(m: Mentions, route: Route, leg: list[int], used: set[int]) -> str | None:
    """A clause about an object passed on the leg: with its side, walked between with another, a door to
    ignore, or one to look out for."""
    g = m.g
    cands = [p for p in route.passes if p.edge in leg and p.obj not in used]
    if not cands:
        return None
    for p in cands:
        other = [q for q in cands if q.side != p.side and abs(q.along - p.along) < 1.0 and q.obj != p.obj]
        if other and g.chance(0.3):
            q = other[0]
            used.update((p.obj, q.obj))
            a, b = m.ref.surfaces[p.obj][0], m.ref.surfaces[q.obj][0]
            pair = f"the two {plural(a)}" if a == b else f"{m.seen(p.obj)} and {m.seen(q.obj)}"
            return f"{g('<walk>')} {g('<between>')} {pair}"
    p = g.pick(cands)
    used.add(p.obj)
    name, side = m.seen(p.obj), p.side
    surface = m.ref.surfaces[p.obj][0]
    if head_noun(m.h.object_names[p.obj]) == "door" and g.chance(0.5):
        return g("<ignore>", obj=f"the {surface}", side=side)
    if p.lateral < 0.9 and g.chance(0.4):
        return g("<watch>", obj=name)
    if p.lateral < 1.2 and m.h.object_names[p.obj] in LONG and g.chance(0.4):
        return g("<along>", obj=name)
    if g.chance(0.15):
        return g("<keep_side>", obj=name, side=side, other="left" if side == "right" else "right")
    return g.pick(
        [
            f"{g('<pass>')} {name} {g('<on_side>', side=side)}",
            f"{g('<pass>')} {name}",
            f"{g('<walk>')} {g('<past>')} {name}",
            f"{g('<walk>')} with {name} {g('<on_side>', side=side)}",
            f"keep {name} {g('<on_side>', side=side)}",
            g("<see>", obj=name, a_obj=indefinite(f"the {surface}"), side=side),
        ]
    )


def passed_count(m: Mentions, route: Route, leg: list[int]) -> str | None:
    """'pass two doors on your left' where the leg passes several objects of one class on one side."""
    for p in route.passes:
        if p.edge not in leg:
            continue
        surface = head_noun(m.h.object_names[p.obj])
        run = [q for q in route.side_passes(surface, p.side) if q.edge in leg]
        if len(run) >= 2 and route.countable(surface):
            count = NUMBERS[len(run)] if len(run) > 2 or m.g.chance(0.7) else m.g.pick(["a pair of", "a couple of"])
            return m.g("<count_pass>", count=count, plural=plural(surface), side=p.side)
    return None


def turn_place(m: Mentions, route: Route, leg: list[int], used: set[int]) -> str | None:
    """Where the turn that starts a leg happens: at the top of the stairs, as a room is entered, after the
    n-th door on a side, or at an object by the turning point."""
    g, ref = m.g, m.ref
    node = leg[0]
    options = []
    climb = route.level_change(node)
    prev = next(leg_ for leg_ in reversed(route.legs) if leg_[0] < node)
    if route.rooms[prev[0]] == route.rooms[node] and at_end(m.h, route, prev):
        options.append(g("<end_of>", room=m.room(route.rooms[node])))
    if climb:
        options.append(g("<top_stairs>" if climb > 0 else "<bottom_stairs>"))
    elif route.rooms[node] != route.rooms[node - 1]:
        options.append(g("<on_entering>", room=m.room(route.rooms[node])))
    for side in ("left", "right"):
        for surface in ("door", "window", "picture"):
            before = route.side_passes(surface, side, before=route.arc[node])
            if (
                before
                and len(before) <= len(ORDINALS)
                and route.arc[node] - before[-1].along < 2.0
                and route.countable(surface)
            ):
                options.append(f"after the {ORDINALS[len(before) - 1]} {surface} {g('<on_side>', side=side)}")
    near = ref.nearest_object(route.path[node], exclude=used)
    if near is not None and np.linalg.norm(ref.xy[near] - m.h.positions[route.path[node], :2]) < 1.5:
        used.add(near)
        options.append(f"{g('<at_node>')} {m.seen(near)}")
    return g.pick(options) if options else None


def enter_room(m: Mentions, route: Route, j: int) -> str:
    """Moving from node j - 1 into another room at node j (up or down the stairs where the storey changes),
    sometimes saying what the room holds."""
    g = m.g
    room = m.room(route.rooms[j])
    contents = room_contents(m, route.rooms[j]) if " with" not in room and " has" not in room else None
    if contents and not route.level_change(j) and g.chance(0.2):
        return f"{g('<go_in>')} {room}, {g('<contents>', contents=contents)}"
    return go_into(m, route, j)


def room_contents(m: Mentions, room: int) -> str | None:
    """'a sofa and two chairs': a few of the kinds of landmark the room holds, with their counts."""
    g, h = m.g, m.h
    counts: dict[str, int] = {}
    for k in m.ref.landmark_objects(room):
        if head_noun(h.object_names[k]) not in ("door", "window"):
            counts[h.object_names[k]] = counts.get(h.object_names[k], 0) + 1
    if not counts:
        return None
    kinds = sorted(counts)
    chosen = [kinds[i] for i in g.rng.permutation(len(kinds))[: int(g.rng.integers(1, 4))]]
    items = []
    for kind in chosen:
        w = g.pick(words_for(kind, OBJECT_WORDS)[:2])
        items.append(indefinite(w) if counts[kind] == 1 else f"{NUMBERS[min(counts[kind], 15)]} {plural(w)}")
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def go_into(m: Mentions, route: Route, j: int) -> str:
    """Entering the room of node j from that of node j - 1: through the door walked, up or down the stairs, or
    plainly (into it, out of the last one)."""
    g, ref = m.g, m.ref
    room, prev = m.room(route.rooms[j]), m.room(route.rooms[j - 1])
    door = route.through.get(j - 1)
    if door is not None and g.chance(0.3):
        return f"{g('<walk>')} through {m.seen(door)} into {room}"
    climb = route.level_change(j)
    if climb:
        stairs = g("<up>" if climb > 0 else "<down_stairs>", floor=ref.floor(route.rooms[j]))
        return g.pick(
            [
                f"{stairs} {g('<and>')} {g('<go_in>')} {room}",
                f"{stairs} to {room}",
                f"{stairs}, arriving in {room}",
                f"{stairs} into {room}",
            ]
        )
    return g.pick(
        [
            f"{g('<go_in>')} {room}",
            f"{g('<go_in>')} {room}",
            f"{g('<walk>')} through {g('<door>')} into {room}",
            f"{g('<exit>')} {prev} {g('<and>')} {g('<go_in>')} {room}",
            f"{g('<exit>')} {prev} into {room}",
            f"go through {g('<door>')} to {room}",
            f"{g('<walk>')} {g('<towards>')} {room} and {g('<go_in>')} it",
        ]
    )


def walk_within(m: Mentions, route: Route, leg: list[int]) -> str:
    """Walking a leg inside one room: across it, to its far end, over a rug or under a lamp, a distance."""
    g = m.g
    room = route.rooms[leg[0]]
    name = m.room(room)
    metres = route.arc[leg[-1] + 1] - route.arc[leg[0]]
    overhead = [k for e in leg for k in route.overhead.get(e, [])]
    if overhead and g.chance(0.5):
        k = g.pick(overhead)
        return g(OVERHEAD[m.h.object_names[k]], obj=m.seen(k))
    if metres > 2.0 and at_end(m.h, route, leg) and g.chance(0.5):
        return g("<to_end>", room=name)
    if m.h.room_types[room] in HALL_LIKE:
        return g.pick(
            [f"{g('<walk>')} {g('<down>')} {name}", f"follow {name}", f"{g('<walk>')} {distance_words(metres, g)}"]
        )
    return g.pick(
        [
            f"{g('<walk>')} {g('<manner>')} {g('<across>')} {name}",
            f"cross {name}",
            f"{g('<walk>')} {distance_words(metres, g)}",
            f"{g('<walk>')} {g('<forward>')} {distance_words(metres, g)}",
            f"continue {g('<forward>')}",
        ]
    )


def at_end(h: HouseTasks, route: Route, leg: list[int]) -> bool:
    """Whether the leg ends at the viewpoint of its room that lies furthest along the walking direction."""
    end = route.path[leg[-1] + 1]
    room = h.vp_room[end]
    hd = route.headings[leg[-1]]
    u = np.array([np.sin(hd), np.cos(hd)])
    others = [v for v in h.graph.nodes if h.vp_room[v] == room]
    reach = (np.asarray(h.positions, dtype=np.float64)[others, :2] - h.positions[end, :2]) @ u
    return route.rooms[leg[0]] == room and float(reach.max()) < 0.3


def avoid_room(m: Mentions, route: Route, leg: list[int]) -> str | None:
    """'don't go into the kitchen': a room next to one the leg walks through that the path never enters."""
    near = {r for j in range(leg[0], leg[-1] + 2) for r in m.ref.adjacent[route.rooms[j]]} - set(route.rooms)
    near = {r for r in near if m.ref.rooms(r)}
    return m.g("<avoid>", room=m.room(m.g.pick(sorted(near)))) if near else None


def until_object(m: Mentions, route: Route, leg: list[int]) -> str | None:
    """'until you reach the sofa': an object right by the leg's last node, ahead in the walking direction."""
    h, ref = m.h, m.ref
    node = route.path[leg[-1] + 1]
    obj = ref.nearest_object(node)
    if obj is None or obj in (m.goal_object(route),):
        return None
    hd = route.headings[leg[-1]]
    rel = ref.xy[obj] - h.positions[node, :2]
    if np.linalg.norm(rel) > 1.6 or float(rel @ [np.sin(hd), np.cos(hd)]) < -0.2:
        return None
    return m.g("<until>", x=m.seen(obj))


def start_orientation(m: Mentions, route: Route) -> str | None:
    """An orientation at the start: what the walker faces, has behind them or on one side."""
    h, g, ref = m.h, m.g, m.ref
    s = route.path[0]
    slots: dict = {}
    for k in ref.landmark_objects(h.vp_room[s]):
        rel = ref.xy[k] - h.positions[s, :2]
        if not 0.8 < float(np.linalg.norm(rel)) < 5.0:
            continue
        delta = wrap_angle(heading_between(np.zeros(2), rel) - route.start_heading)
        if abs(delta) < np.deg2rad(20):
            slots.setdefault("facing", m.seen(k))
        elif abs(delta) > np.deg2rad(160) and route.turns[0][0] == "straight":
            slots.setdefault("behind_start", m.seen(k))
        elif np.deg2rad(70) < abs(delta) < np.deg2rad(110) and "side_start" not in slots:
            slots["side_start"], slots["side"] = m.seen(k), "right" if delta > 0 else "left"
    rule = {"facing": "<facing>", "behind_start": "<with_behind>", "side_start": "<with_side>"}
    options = [k for k in rule if slots.get(k)]
    return g(rule[g.pick(options)], **slots) if options else None


def join(g: Grammar, parts: list[str], joiner: str = "<and>") -> str:
    """Clauses joined by random conjunctions (tidy removes the space left before punctuation)."""
    text = parts[0]
    for p in parts[1:]:
        text += f" {g(joiner)} {p}"
    return text
