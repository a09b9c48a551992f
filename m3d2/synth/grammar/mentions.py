"""The rooms and objects one instruction mentions: each named at its first mention (singled out in the house,
or on the route) and called the same way after, until the next instruction starts afresh."""

from __future__ import annotations

import networkx as nx
import numpy as np

from m3d2.synth.grammar.expand import Grammar, tidy
from m3d2.synth.grammar.lexicon import plural
from m3d2.synth.grammar.referrer import Referrer
from m3d2.synth.grammar.route import Route
from m3d2.synth.instructions import HouseTasks


class Mentions:
    """The state of the instruction being written for one house: its generator (one for every choice), the
    house's :class:`~.referrer.Referrer`, the route described, and the phrase each room and object got at its
    first mention, so that later mentions agree with it."""

    def __init__(self, house: HouseTasks, rng: np.random.Generator):
        self.h, self.g = house, Grammar(rng)
        self.ref = Referrer(house, rng)
        self.names: dict[tuple[str, int], str] = {}  # the current instruction's phrase for a room / object
        self.route: Route | None = None  # the path being described
        self.relative = False  # whether the instruction follows the route (so that 'the next bedroom' is clear)
        self._walks: dict[int, dict[int, float]] = {}  # walking distances from a start viewpoint

    def room(self, r: int) -> str:
        """The phrase for a room, chosen at its first mention in an instruction: one that singles it out in the
        house, else one that does so on the route ('the hallway you are in', 'the next bedroom', 'the nearest
        bathroom'); later mentions call it by its noun where no other room of that noun was named."""
        if ("room", r) in self.names:  # 'the bedroom' again, unless another bedroom came up
            first = self.names["room", r]
            noun = next((w for w in self.ref.room_words(r) if w in first), self.ref.room_words(r)[0])
            kind = self.h.room_types[r]
            others = [k for k in self.names if k[0] == "room" and k[1] != r and self.h.room_types[k[1]] == kind]
            return first if others else f"the {noun}"
        g, found = self.g, self.ref.rooms(r)
        self.names["room", r] = g(g.pick(found or self.on_route(r)))
        return self.names["room", r]

    def on_route(self, r: int) -> list[str]:
        """Names that single out a room on the current route: where the walker starts, the next one entered (in a
        route-following instruction), the nearest of its type from the start, the one off the room before it;
        'one of the bedrooms' where none does."""
        route, words, g = self.route, self.ref.room_words(r)[:2], self.g
        if r == route.rooms[0]:
            return [f"the {w} you are in" for w in words] + [f"this {w}" for w in words] + [f"the current {words[0]}"]
        out = [f"the next {w}" for w in words] + [f"another {w}" for w in words] if self.relative else []
        if r in route.rooms and r == route.rooms[-1]:
            if self._nearest(route, r):
                out += [f"the nearest {w}" for w in words] + [f"the closest {words[0]}", f"the {words[0]} nearest you"]
            before = route.rooms[route.rooms.index(r) - 1]
            if self.ref.rooms(before):
                out += [f"the {w} off {g(g.pick(self.ref.rooms(before)))}" for w in words]
            for k in self.ref.landmark_objects(r):  # a room holding an object that is one of a kind in the house
                out += [f"the {w} with {g(p)}" for p in self.ref.objects(k, False)[:2] for w in words[:1]]
        return out or [f"one of the {plural(w)}" for w in words]

    def _nearest(self, route: Route, r: int) -> bool:
        """Whether room r is, by walking distance from the start, clearly the nearest room of its type."""
        h = self.h
        if route.path[0] not in self._walks:
            self._walks[route.path[0]] = nx.single_source_dijkstra_path_length(h.graph, route.path[0])
        far = self._walks[route.path[0]]

        def reach(room: int) -> float:
            return min((d for v, d in far.items() if h.vp_room[v] == room), default=np.inf)

        twins = [t for t, kind in enumerate(h.room_types) if kind == h.room_types[r] and t != r]
        return reach(r) + 1.0 < min((reach(t) for t in twins), default=np.inf)

    def obj(self, k: int) -> str:
        """The phrase for an object that singles it out in its room, chosen once per instruction ('one of the
        chairs' where nothing does)."""
        if ("obj", k) not in self.names:
            found = self.ref.objects(k)
            self.names["obj", k] = self.g(self.g.pick(found)) if found else self.ref.fallback(k)
        return self.names["obj", k]

    def seen(self, k: int) -> str:
        """The phrase for an object the walker sees where the instruction places it (on your left, at the turn),
        so that it need not be unique: its name, perhaps with its colour, finish or size."""
        if ("seen", k) not in self.names:
            self.names["seen", k] = self.g(self.g.pick(self.ref.plain(k)))
        return self.names["seen", k]

    def goal_object(self, route: Route) -> int | None:
        """The landmark object nearest to the goal (what the closing sentence stops by), if any."""
        return self.ref.nearest_object(route.path[-1])

    def distinct(self, write, n: int = 3, exclude: list[str] = (), tries: int = 30) -> list[str]:
        """``n`` distinct texts from ``write`` (each with fresh names), none of them in ``exclude``."""
        out: list[str] = []
        for _ in range(tries):
            self.names = {}
            text = tidy(write())
            if text not in out and text not in exclude:
                out.append(text)
            if len(out) == n:
                break
        return out
