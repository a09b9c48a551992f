"""Noun phrases that single a room or an object out within its house (by colour, material, size, a relation
to another object, or the room), as lists of true candidates for the grammar to choose from."""

from __future__ import annotations

import functools

import numpy as np

from m3d2.synth.catalog import ON_TOP
from m3d2.synth.grammar.appearance import (
    COLOUR_WORDS,
    FINISHES,
    FRAMED,
    MATERIAL_WORDS,
    NO_COLOUR,
    UPHOLSTERED,
    colour_name,
    finish_of,
    material_name,
    size_word,
)
from m3d2.synth.grammar.lexicon import (
    FLOORS,
    HANGING,
    NUMBERS,
    OBJECT_WORDS,
    ROOM_WORDS,
    head_noun,
    indefinite,
    plural,
    words_for,
)
from m3d2.synth.instructions import NOT_LANDMARKS, Describer, HouseTasks


def _per_instance(method):
    """Cache a method's results (positional arguments only) on its instance: a Referrer serves one house."""

    @functools.wraps(method)
    def cached(self, *args):
        memo = self.__dict__.setdefault("_memo", {})
        key = (method.__name__, *args)
        if key not in memo:
            memo[key] = method(self, *args)
        return memo[key]

    return cached


LANDMARK_SKIP = NOT_LANDMARKS - {"box"}  # boxes are landmarks too, as people name them


class Referrer(Describer):
    """Noun phrases for rooms and objects that single them out within the house, as lists of candidates (all
    true and distinguishing) for the grammar to choose from."""

    def __init__(self, house: HouseTasks, rng: np.random.Generator):
        super().__init__(house, rng)
        h = house
        self.xy = np.asarray(h.object_centers, dtype=np.float64)[:, :2]
        self.surfaces = [self._surfaces(k) for k in range(len(h.object_names))]
        sizes = h.object_sizes
        self.size_word = [None if sizes is None else size_word(n, sizes[k]) for k, n in enumerate(h.object_names)]
        colours = h.object_colors if h.object_colors is not None else [None] * len(h.object_names)
        self.rgb = [None if c is None else np.asarray(c, dtype=np.float64) for c in colours]
        self.colour = [
            None if c is None or n in NO_COLOUR else colour_name(c) for c, n in zip(self.rgb, h.object_names)
        ]
        self.material = [None if c is None else material_name(c, n) for c, n in zip(self.rgb, h.object_names)]
        self.finish = [None if m is None else finish_of(c, m) for c, m in zip(self.rgb, self.material)]
        self.levels = h.room_levels or [0] * len(h.room_types)
        self.adjacent = {r: set() for r in range(len(h.room_types))}
        for a, b in h.graph.edges:
            ra, rb = h.vp_room[a], h.vp_room[b]
            if ra != rb:
                self.adjacent[ra].add(rb)
                self.adjacent[rb].add(ra)
        floors = {h.object_rooms[k]: k for k, n in enumerate(h.object_names) if n == "floor"}
        self.floors = floors  # room -> its floor object (the room's extent and floor colour)
        self.area = {r: float(sizes[k][0] * sizes[k][1]) for r, k in floors.items()} if sizes is not None else {}

    def landmark_objects(self, room: int) -> list[int]:
        h = self.h
        return [
            k for k, (n, r) in enumerate(zip(h.object_names, h.object_rooms)) if r == room and n not in LANDMARK_SKIP
        ]

    def _surfaces(self, k: int) -> list[str]:
        """The words that name object k: its kind's, its head noun, and what its room or neighbours make it (a tall
        cabinet in a bedroom is a wardrobe, a cabinet under a TV a TV stand, a chair at a dining table a dining
        chair)."""
        h = self.h
        name, room = h.object_names[k], h.room_types[h.object_rooms[k]]
        out = [*words_for(name, OBJECT_WORDS), *([head_noun(name)] if " " in name else [])]

        def near(kind: str, within: float) -> bool:
            return any(
                n == kind and np.linalg.norm(self.xy[j] - self.xy[k]) < within for j, n in enumerate(h.object_names)
            )

        tall = h.object_sizes is not None and h.object_sizes[k][2] > 1.5
        if name == "cabinet":
            out += ["wardrobe", "armoire"] if room == "bedroom" and tall else []
            out += ["bathroom cabinet"] if room == "bathroom" else []
            out += ["TV stand", "TV cabinet"] if near("tv", 0.35) else []
        if name == "sink" and room in ("bathroom", "laundry room"):
            out += ["bathroom sink"] if room == "bathroom" else ["laundry sink", "utility sink"]
        if name == "chair" and near("dining table", 1.1):
            out += ["dining chair"]
        if name == "desk" and near("computer monitor", 0.5):
            out += ["computer desk"]
        if name == "cabinet" and room == "dining room" and not tall:
            out += ["sideboard", "buffet"]
        if name == "table lamp":
            out += ["desk lamp"] if near("desk", 0.6) else ["bedside lamp", "reading lamp"] if room == "bedroom" else []
        if name == "stool" and room == "kitchen":
            out += ["kitchen stool", "bar stool"]
        if name == "dining table" and room == "kitchen":
            out += ["kitchen table"]
        if name == "sofa" and h.object_sizes is not None and h.object_sizes[k][0] < 1.95:
            out += ["loveseat"]
        return out

    # Objects.
    @_per_instance
    def matches(self, surface: str, room: int | None = None) -> list[int]:
        """Objects a bare 'the <surface>' could mean (in ``room``, if given)."""
        h = self.h
        return [k for k, s in enumerate(self.surfaces) if surface in s and (room is None or h.object_rooms[k] == room)]

    def _attributes(self, obj: int, rivals: list[int], surface: str) -> list[str]:
        """'the red chair', 'the wooden chair', 'the larger chair', 'the picture with the brown frame' ...: what obj
        has and none of the rivals has."""
        name, sizes = self.h.object_names[obj], self.h.object_sizes
        looks, sized = [], []  # colour and material words (of the frame, for framed things); size words
        c = self.colour[obj]
        if c and all(self.colour[r] != c and np.linalg.norm(self.rgb[r] - self.rgb[obj]) > 0.15 for r in rivals):
            looks += COLOUR_WORDS.get(c, [c])
        m = self.material[obj]
        if m and all(self.material[r] is not None and self.material[r] != m for r in rivals):
            looks += MATERIAL_WORDS.get(m, [m]) + (["upholstered"] if m == "fabric" and name in UPHOLSTERED else [])
        f = self.finish[obj]
        if f in FINISHES and all(self.finish[r] is not None and self.finish[r] != f for r in rivals):
            looks += FINISHES[f]
        if sizes is not None and rivals:
            vol = [float(np.prod(sizes[k])) for k in (obj, *rivals)]
            z = [float(sizes[k][2]) for k in (obj, *rivals)]
            for ok, words in (
                (vol[0] > 1.3 * max(vol[1:]), ("larger", "largest")),
                (vol[0] * 1.3 < min(vol[1:]), ("smaller", "smallest")),
                (z[0] > max(z[1:]) + 0.25 and z[0] > 1.2 * max(z[1:]), ("taller", "tallest")),
                (z[0] + 0.25 < min(z[1:]) and z[0] * 1.2 < min(z[1:]), ("lower", "lowest")),
            ):
                if ok:  # a comparative against one rival, a superlative against several
                    sized.append(f"<{words[len(rivals) > 1]}>")
        word = self.size_word[obj]
        if word and all(self.size_word[r] != word for r in rivals):
            sized.append(word)
        if name in FRAMED:
            return [f"the {surface} with the {w} frame" for w in looks] + [f"the {w} {surface}" for w in sized]
        return [f"the {w} {surface}" for w in looks + sized]

    def _refs(self, room: int, exclude: set[int]) -> list[tuple[int, str]]:
        """Objects of the room that 'the <surface>' names on their own there (to relate others to)."""
        out = []
        for k in self.landmark_objects(room):
            if k in exclude:
                continue
            s = self.surfaces[k][0]
            if self.matches(s, room) == [k]:
                out.append((k, f"the {s}"))
        return out

    def _relations(self, obj: int, rivals: list[int], surface: str) -> list[str]:
        """'the chair closest to the window', 'the lamp between the sofa and the bookshelf' ... true of obj and
        of none of the rivals (in the same room)."""
        room = self.h.object_rooms[obj]
        refs = self._refs(room, {obj, *rivals})
        group = [obj, *rivals]
        out = []
        for ref, name in refs:
            d = np.linalg.norm(self.xy[group] - self.xy[ref], axis=1)
            order = np.argsort(d)
            if group[order[0]] == obj and d[order[1]] - d[order[0]] > 0.5:
                out.append(f"the {surface} <rel_clause> <closest> {name}")
            if group[order[-1]] == obj and d[order[-1]] - d[order[-2]] > 0.8:
                out.append(f"the {surface} <rel_clause> <furthest> {name}")
        for i, (a, na) in enumerate(refs):
            for b, nb in refs[i + 1 :]:
                if [k for k in group if self._between(k, a, b)] == [obj]:
                    out.append(f"the {surface} <rel_clause> <lies_between> {na} and {nb}")
        return out

    def support(self, k: int) -> int | None:
        """The object that k stands on (the nearest in plan of the kinds it is placed on), if any."""
        supports = ON_TOP.get(self.h.object_names[k], ((), 0))[0]
        cands = [j for j, n in enumerate(self.h.object_names) if n in supports]
        if not cands:
            return None
        d = np.linalg.norm(self.xy[cands] - self.xy[k], axis=1)
        return cands[int(np.argmin(d))] if d.min() < 0.6 else None

    def _between(self, k: int, a: int, b: int) -> bool:
        ab = self.xy[b] - self.xy[a]
        n = float(np.linalg.norm(ab))
        if not 0.8 < n < 5.0:
            return False
        t = float((self.xy[k] - self.xy[a]) @ ab) / n**2
        rel = self.xy[k] - self.xy[a]
        off = abs(float(ab[0] * rel[1] - ab[1] * rel[0])) / n
        return 0.25 < t < 0.75 and off < 0.6

    @_per_instance
    def objects(self, obj: int, in_room: bool = True) -> list[str]:
        """Phrases that single out obj among the objects of its room (``in_room``, for a reader who knows the
        room) or of the house; empty when none does."""
        room = self.h.object_rooms[obj]
        out = []
        for surface in self.surfaces[obj]:
            rivals = [k for k in self.matches(surface, room if in_room else None) if k != obj]
            s = self.support(obj)
            on = f"the {surface} <on_top> the {self.surfaces[s][0]}" if s is not None else None
            if not rivals:
                out.append(f"the {surface}")
                out += self._attributes(obj, [], surface)
                out += [on] if on else []
                out += [f"the {surface} <on_wall>"] if self.h.object_names[obj] in HANGING else []
            else:
                out += self._attributes(obj, rivals, surface)
                if on and all(
                    (t := self.support(r)) is None or self.surfaces[t][0] != self.surfaces[s][0] for r in rivals
                ):
                    out.append(on)
                if all(self.h.object_rooms[r] == room for r in rivals):
                    out += self._relations(obj, rivals, surface)
        out += self._door_to(obj, in_room)
        if not in_room and not out:
            out = [f"{p} in {r}" for p in self.objects(obj) for r in self.rooms(room)]
        return out

    @_per_instance
    def door_rooms(self, k: int) -> frozenset[int]:
        """The rooms a door joins: its own, and those of the viewpoints right by it (the layout puts one 0.75 m
        beyond each side of every door where there is room)."""
        h = self.h
        near = np.linalg.norm(np.asarray(h.positions, dtype=np.float64)[:, :2] - self.xy[k], axis=1) < 0.8
        return frozenset({h.object_rooms[k], *(h.vp_room[v] for v in np.nonzero(near)[0])})

    def _door_to(self, k: int, in_room: bool) -> list[str]:
        """'the door to the kitchen': a door named by the room beyond it, where no other door (of its room, or of
        the house) joins the same two rooms."""
        h = self.h
        if h.object_names[k] != "door" or len(self.door_rooms(k)) != 2:
            return []
        pair = self.door_rooms(k)
        doors = [j for j, n in enumerate(h.object_names) if n == "door" and j != k]
        if any(self.door_rooms(j) == pair for j in doors if not in_room or h.object_rooms[j] == h.object_rooms[k]):
            return []
        out = []
        for r in pair - {h.object_rooms[k]}:
            for name in self.rooms(r)[:3]:
                out += [f"the door to {name}", f"the door leading to {name}", f"the door into {name}"]
        return out

    @_per_instance
    def plain(self, obj: int) -> list[str]:
        """Names of an object that are true of it but need not single it out: 'the chair', 'the red chair'."""
        words = self.surfaces[obj]
        out = [f"the {words[0]}"] * 4 + [f"the {w}" for w in words[1:]]
        adjectives = [*COLOUR_WORDS.get(self.colour[obj], [self.colour[obj]] if self.colour[obj] else [])]
        adjectives += FINISHES.get(self.finish[obj], []) + ([self.size_word[obj]] if self.size_word[obj] else [])
        adjectives += MATERIAL_WORDS.get(self.material[obj], [])
        if self.h.object_names[obj] not in FRAMED:
            out += [f"the {a} {w}" for a in adjectives for w in words[:2]]
        return out

    def fallback(self, obj: int) -> str:
        """What to call an object that nothing singles out: 'one of the chairs'."""
        return f"one of the {plural(self.surfaces[obj][0])}"

    # Rooms.
    @_per_instance
    def room_words(self, room: int) -> list[str]:
        """Nouns for a room: its type's words, plus 'TV room' or 'kitchenette' where its contents or size say so."""
        h = self.h
        kind = h.room_types[room]
        words = list(words_for(kind, ROOM_WORDS))
        if kind == "living room" and "tv" in {h.object_names[k] for k in self.landmark_objects(room)}:
            words += ["TV room"] if not any("TV room" in words_for(t, ROOM_WORDS) for t in h.room_types) else []
        if kind == "kitchen" and self.area.get(room, 99) < 9:
            words.append("kitchenette")
        return words

    @_per_instance
    def room_facts(self, room: int) -> dict[tuple, list[str]]:
        """What is true of a room, keyed by the fact, each with the words that say it after the room's noun: its
        storey, a neighbouring room type, a kind of furnishing (of a colour), at least n of a kind, its floor."""
        h = self.h
        facts: dict[tuple, list[str]] = {}
        lv = self.levels[room]
        if len(set(self.levels)) > 1:
            facts["level", lv] = [f"on {f}" for f in FLOORS.get(lv, [f"level {lv + 1}"])]
            facts["level", lv] += ["upstairs"] if lv == max(self.levels) else ["downstairs"] if lv == 0 else []
        for nb in sorted(self.adjacent[room]):
            t = h.room_types[nb]
            one = h.room_types.count(t) == 1  # the only one of its kind, else one of several ("an office")
            names = [f"the {w}" if one else indefinite(f"the {w}") for w in (*words_for(t, ROOM_WORDS)[:2], t)]
            facts["next", t] = [f"next to {n}" for n in names[:-1]] + [f"beside {names[-1]}"]
        counts: dict[str, int] = {}
        for k in self.landmark_objects(room):
            noun = head_noun(h.object_names[k])
            counts[noun] = counts.get(noun, 0) + 1
            word = words_for(h.object_names[k], OBJECT_WORDS)[0]
            if self.colour[k] and noun not in ("door", "window"):
                facts["colour", self.colour[k], noun] = [f"with the {self.colour[k]} {word}"]
        for noun, n in counts.items():
            word = words_for(noun, OBJECT_WORDS)[0]
            if noun not in ("door", "window", "picture"):
                facts["has", noun] = (
                    [f"with the {word}", f"that has the {word}"] if n == 1 else [f"with the {plural(word)}"]
                )
            for m in range(2, min(n, 4) + 1):  # 'with two windows' holds of every room with at least two
                facts["count", noun, m] = [f"with {NUMBERS[m]} {plural(word)}"]
        k = self.floors.get(room)
        if k is not None and self.colour[k]:
            facts["floor", self.colour[k]] = [f"with the {self.colour[k]} floor"]
        return facts

    @_per_instance
    def rooms(self, room: int) -> list[str]:
        """Phrases that single out a room in the house: its type where that is unique, else the type with one fact
        (or two together) that no other room of the type has, or its size; empty where nothing does."""
        h = self.h
        words = self.room_words(room)
        twins = [r for r, t in enumerate(h.room_types) if t == h.room_types[room] and r != room]
        elsewhere = {h.object_names[k] for r in range(len(h.room_types)) if r != room for k in self.landmark_objects(r)}
        only_here = sorted({h.object_names[k] for k in self.landmark_objects(room)} - elsewhere - {"door", "window"})
        with_one = [f"the room with the {words_for(n, OBJECT_WORDS)[0]}" for n in only_here[:1]]
        if not twins:
            return [f"the {w}" for w in words] * 3 + with_one
        mine, theirs = self.room_facts(room), [set(self.room_facts(t)) for t in twins]
        out = list(with_one)
        for fact, said in mine.items():
            if all(fact not in th for th in theirs):
                out += [f"the {w} {p}" for w in words for p in said]
        lv = self.levels[room]
        if ("level", lv) in mine and all(self.levels[t] != lv for t in twins):
            out += [f"the {'upstairs' if lv else 'downstairs'} {w}" for w in words]
        if room in self.area and all(t in self.area for t in twins):
            a, others = self.area[room], [self.area[t] for t in twins]
            if a > 1.3 * max(others):
                out += [f"the {'larger' if len(twins) == 1 else 'largest'} {w}" for w in words]
                out += ["the <master>"] if h.room_types[room] == "bedroom" else []
            if a * 1.3 < min(others):
                out += [f"the {'smaller' if len(twins) == 1 else 'smallest'} {w}" for w in words]
        if len(out) > len(with_one):
            return out
        facts = sorted(mine)
        for i, f1 in enumerate(facts):  # two facts that together no twin has
            for f2 in facts[i + 1 :]:
                if f1[0] != f2[0] and all(not (f1 in th and f2 in th) for th in theirs):
                    p1, p2 = mine[f1][0], mine[f2][0]
                    out += [
                        f"the {w} {p1} {'and' + p2[4:] if p1.startswith('with') and p2.startswith('with') else p2}"
                        for w in words[:2]
                    ]
            if len(out) >= 6:
                break
        return out

    def floor(self, room: int) -> list[str]:
        """Names of the storey a room is on."""
        lv = self.levels[room]
        return FLOORS.get(lv, [f"level {lv + 1}"])
