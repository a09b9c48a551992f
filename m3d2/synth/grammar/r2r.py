"""The three R2R styles, each one instruction for a route: step by step (turns, where they happen, rooms and
landmarks per leg), landmarks in the order met, and the goal only; :func:`write_r2r` gives one of each."""

from __future__ import annotations

from m3d2.synth.grammar.clauses import (
    avoid_room,
    distance_words,
    enter_room,
    join,
    passed_count,
    passed_landmark,
    room_contents,
    start_orientation,
    turn_place,
    turn_words,
    until_object,
    walk_within,
)
from m3d2.synth.grammar.expand import tidy
from m3d2.synth.grammar.mentions import Mentions
from m3d2.synth.grammar.route import Route
from m3d2.synth.grammar.stop import stop_clause


def step_by_step(m: Mentions, route: Route) -> str:
    """Turns (and where they happen), then per leg the room entered or a landmark passed."""
    g, m.relative = m.g, True
    used = {o for o in [m.goal_object(route)] if o is not None}
    legs = []
    for i, leg in enumerate(route.legs):
        turn, prefix = turn_words(g, route, leg[0]), ""
        entered = [j for j in range(leg[0] + 1, leg[-1] + 2) if route.rooms[j] != route.rooms[j - 1]]
        if i and route.through.get(leg[0]) is not None and entered[:1] == [leg[0] + 1] and g.chance(0.4):
            turn = g("<turn_door>", turn=turn)  # the door is where the walker turns to
        if i == 0:
            start = start_orientation(m, route) if g.chance(0.25) else None
            if start is None and route.turns[0][0] != "straight" and g.chance(0.15):
                turn = g("<first_turn>", ing=turn_words(g, route, 0, gerund=True))
            else:
                turn = f"{g('<opener>')} {start + ', ' if start else ''}{turn}"
        else:
            place = turn_place(m, route, leg, used) if g.chance(0.35) else None
            walked = route.arc[leg[0]] - route.arc[route.legs[i - 1][0]]
            if place is None and walked >= 1.5 and g.chance(0.15):
                place = f"after {distance_words(walked, g)}"
            if place and g.chance(0.5):
                turn = f"{turn} {place}"
            elif place:
                prefix, turn = f"{place},", turn
            elif g.chance(0.2):
                prefix, turn = g("<after_ing>", ing=turn_words(g, route, leg[0], gerund=True)), ""
        parts = [turn] if turn else []
        if len(entered) > 1:
            rooms = [m.room(route.rooms[j]) for j in (entered[0], entered[-1])]
            parts.append(
                g.pick(
                    [
                        f"{g('<walk>')} through {rooms[0]} into {rooms[1]}",
                        f"cross {rooms[0]} and {g('<go_in>')} {rooms[1]}",
                    ]
                )
            )
        elif entered:
            parts.append(enter_room(m, route, entered[-1]))
        extra, after = None, [e for e in leg if not entered or e >= entered[-1]]  # edges in the room entered
        if after and g.chance(0.2 if entered else 0.75):
            extra = (passed_count(m, route, after) if g.chance(0.4) else None) or passed_landmark(m, route, after, used)
        if extra:
            parts.append(extra)
        if len(parts) <= (1 if turn else 0):
            until = until_object(m, route, leg) if g.chance(0.35) and leg is not route.legs[-1] else None
            parts.append(walk_within(m, route, leg) + (f" {until}" if until else ""))
        avoid = avoid_room(m, route, leg) if g.chance(0.05) else None
        if avoid:
            parts.append(avoid)
        text = join(g, parts)
        if i == 0 and g.chance(0.12) and m.ref.rooms(route.rooms[0]) and (contents := room_contents(m, route.rooms[0])):
            text = g("<start_room>", start=m.room(route.rooms[0]), contents=contents) + ". " + text
        if entered and g.chance(0.1):
            text += ". " + g("<now_in>", room=m.room(route.rooms[entered[-1]])) + "."
        if legs:  # a leg that opens with where it starts ("After turning left, ...") follows a full stop
            text = (". " if prefix or legs[-1].endswith(".") else f" {g('<next>')} ") + f"{prefix} {text}"
        legs.append(text)
    return tidy("".join(legs) + " " + stop_clause(m, route))


def landmarks(m: Mentions, route: Route) -> str:
    """A chain of landmarks and rooms in the order met, with few turns."""
    g, m.relative = m.g, True
    if g.chance(0.3):
        return landmark_summary(m, route)
    used = {o for o in [m.goal_object(route)] if o is not None}
    parts = [g("<around>")] if route.turns[0][0] == "around" else []
    turned = bool(parts)
    for e in range(len(route.path) - 1):  # in the order met; an edge through a doorway has no landmark
        crossing = route.rooms[e + 1] != route.rooms[e]
        passes = [p for p in route.passes if p.edge == e and p.obj not in used]
        if passes and not crossing and g.chance(0.6):
            p = g.pick(passes)
            used.add(p.obj)
            name = m.seen(p.obj)
            options = [f"{g('<pass>')} {name}", f"{g('<walk>')} {g('<past>')} {name}"]
            parts.append(g.pick(options))
        if not crossing:
            continue
        if route.level_change(e + 1):
            parts.append(enter_room(m, route, e + 1))
            continue
        room = m.room(route.rooms[e + 1])
        parts.append(
            g.pick(
                [
                    f"{g('<go_in>')} {room}",
                    f"{g('<walk>')} through {g('<door>')} into {room}",
                    f"{g('<walk>')} {g('<towards>')} {room}",
                    f"head for {room}",
                    f"make for {room}",
                ]
            )
        )
    if len(parts) == turned:
        parts.append(walk_within(m, route, route.legs[0]))
    if len(parts) > 4:  # a few of them, in order
        parts = [parts[i] for i in sorted(g.rng.choice(len(parts), 4, replace=False))]
    parts[0] = f"{g('<opener>')} {parts[0]}"
    return tidy(join(g, parts) + " " + stop_clause(m, route))


def landmark_summary(m: Mentions, route: Route) -> str:
    """The landmark style as one sentence: 'your route takes you past the sofa, into the kitchen and past
    the fridge', then where to stop."""
    g, m.relative = m.g, True
    goal_obj = m.goal_object(route)
    items, used = [], {goal_obj}
    for e in range(len(route.path) - 1):
        p = next((p for p in route.passes if p.edge == e and p.obj not in used), None)
        if p is not None and route.rooms[e + 1] == route.rooms[e] and g.chance(0.7):
            used.add(p.obj)
            items.append(f"{g('<past>')} {m.seen(p.obj)}")
        if route.rooms[e + 1] != route.rooms[e]:
            climb = route.level_change(e + 1)
            if climb:
                items.append("up the stairs" if climb > 0 else "down the stairs")
            items.append(f"{g.pick(['into', 'into', 'through the door into'])} {m.room(route.rooms[e + 1])}")
    if not items:
        items = [f"{g('<across>')} {m.room(route.rooms[0])}"]
    joined = items[0] if len(items) == 1 else ", ".join(items[:-1]) + g.pick([" and ", ", and ", ", then "]) + items[-1]
    return tidy(g("<opener>") + " " + g("<summary>", items=joined) + " " + stop_clause(m, route))


def goal_only(m: Mentions, route: Route) -> str:
    """Where to end up, with at most the start room, a room on the way and a storey change."""
    g, ref, m.relative = m.g, m.ref, False
    goal_room = route.rooms[-1]
    goal = m.room(goal_room)
    opening = g("<goal_open>", goal=goal)
    vias = [r for r in dict.fromkeys(route.rooms) if r not in (route.rooms[0], goal_room) and ref.rooms(r)]
    climb = sum(route.level_change(j) for j in range(1, len(route.rooms)))
    if climb:
        up = g("<up>" if climb > 0 else "<down_stairs>", floor=ref.floor(goal_room))
        opening = g.pick([f"{up} {g('<and>')} {opening}", f"{opening}; {up} first"])
    elif vias and g.chance(0.3):
        opening += " " + g("<via>", via=m.room(g.pick(vias)))
    elif g.chance(0.25):
        opening = g("<goal_state>", goal=goal) + "."
    length = route.arc[-1]
    if (length < 5 or length > 11) and g.chance(0.25):
        opening = opening.rstrip(".") + ". " + g("<trip>" if length < 5 else "<long_trip>") + "."
    if route.rooms[0] != goal_room and m.ref.rooms(route.rooms[0]) and g.chance(0.4):
        start = m.room(route.rooms[0])
        options = [f"{g('<start_from>', start=start)}, {opening}", f"{g('<you_are_in>', start=start)}. {opening}"]
        if not opening.endswith("."):
            options.append(f"{g('<exit>')} {start} {g('<and>')} {opening}")
        opening = g.pick(options)
    return tidy(opening + " " + stop_clause(m, route, sentence=opening.endswith(".")))


def write_r2r(m: Mentions, path: list[int], heading: float) -> list[str]:
    """Three distinct instructions, one in each style, in random order."""
    route = m.route = Route(m.h, path, heading, m.ref)
    styles = [step_by_step, landmarks, goal_only]
    out: list[str] = []
    for i in m.g.rng.permutation(3):
        out += m.distinct(lambda style=styles[i]: style(m, route), 1, exclude=out)
    return out
