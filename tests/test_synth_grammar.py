"""The generative-grammar instruction writer: truthful turns, counts and storeys, disambiguation, determinism."""

from __future__ import annotations

import re

import networkx as nx
import numpy as np
import pytest

from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import read_r2r, read_reverie
from m3d2.synth.grammar.appearance import COLOUR_WORDS
from m3d2.synth.grammar.referrer import Referrer
from m3d2.synth.grammar.route import Route, turn_class
from m3d2.synth.grammar.rules import RULES
from m3d2.synth.grammar.writer import Writer
from m3d2.synth.instructions import HouseTasks
from m3d2.synth.sampling import sample_r2r, sample_reverie
from m3d2.synth.world import SynthConfig, synth_world

RED, BLUE, WHITE = (0.65, 0.15, 0.15), (0.2, 0.32, 0.62), (0.9, 0.9, 0.88)


def make_house(vps, edges, rooms, objects, room_types, levels=None) -> HouseTasks:
    """A hand-made house: viewpoints (x, y), their rooms, edges between them, objects (name, room, (x, y), rgb,
    size) seen from the viewpoints of their room."""
    positions = np.array([[x, y, 1.5] for x, y in vps], dtype=np.float64)
    graph = nx.Graph()
    graph.add_nodes_from(range(len(vps)))
    for a, b in edges:
        graph.add_edge(a, b, weight=float(np.linalg.norm(positions[a] - positions[b])))
    seen = {v: {k: None for k, o in enumerate(objects) if o[1] == rooms[v]} for v in range(len(vps))}
    return HouseTasks(
        scan="handmade000",
        names=[f"vp{v}" for v in range(len(vps))],
        positions=positions,
        vp_room=list(rooms),
        included=np.ones(len(vps), dtype=bool),
        graph=graph,
        room_types=list(room_types),
        object_names=[o[0] for o in objects],
        object_rooms=[o[1] for o in objects],
        object_centers=np.array([[*o[2], 0.5] for o in objects], dtype=np.float64).reshape(-1, 3),
        seen=seen,
        object_colors=np.array([o[3] for o in objects], dtype=np.float64).reshape(-1, 3),
        object_sizes=np.array([o[4] for o in objects], dtype=np.float64).reshape(-1, 3),
        room_levels=levels,
    )


def phrases(*symbols: str) -> list[str]:
    """Every wording of terminal-only rules."""
    return [a.split("*")[0].strip() for s in symbols for a in RULES[s].split("|") if a.strip()]


LEFT = phrases("turn_left", "quarter_left", "sharp_left", "slight_left", "exact_slight_left", "ing_left")
RIGHT = phrases("turn_right", "quarter_right", "sharp_right", "slight_right", "exact_slight_right", "ing_right")


def writings(house, path, heading, seeds=range(40)) -> list[list[str]]:
    return [Writer(house, np.random.default_rng(s)).r2r(path, heading) for s in seeds]


def corridor_turning(sign: float) -> HouseTasks:
    """North along a hallway for 4 m, then east (sign 1) or west (sign -1) into a kitchen; nothing on the left."""
    vps = [(0, 0), (0, 2), (0, 4), (sign * 2, 4), (sign * 4, 4)]
    objects = [("refrigerator", 1, (sign * 5.0, 4.6), WHITE, (0.7, 0.7, 1.8))]  # ahead of the goal
    return make_house(vps, [(0, 1), (1, 2), (2, 3), (3, 4)], [0, 0, 0, 1, 1], objects, ["hallway", "kitchen"])


def test_turn_classes_follow_the_heading_convention():
    assert turn_class(np.pi / 2) == ("turn", "right")  # clockwise positive
    assert turn_class(-np.pi / 2) == ("turn", "left")
    assert turn_class(np.deg2rad(45)) == ("slight", "right")
    assert turn_class(np.deg2rad(10)) == ("straight", None)
    assert turn_class(np.deg2rad(170))[0] == "around"


@pytest.mark.parametrize("sign, good, bad", [(1.0, RIGHT, LEFT), (-1.0, LEFT, RIGHT)])
def test_a_turn_is_worded_with_its_side_only(sign, good, bad):
    house = corridor_turning(sign)
    for texts in writings(house, [0, 1, 2, 3, 4], heading=0.0):
        joined = " ".join(texts).lower()
        assert any(p in joined for p in good), texts
        assert not any(p in joined for p in bad), texts
        assert ("left" in joined) == (sign < 0), texts  # nothing else stands on the left of a right turn


def test_the_three_instructions_of_a_path_are_distinct_and_seeded():
    house = corridor_turning(1.0)
    a = writings(house, [0, 1, 2, 3, 4], 0.0, seeds=range(20))
    assert all(len(set(t)) == 3 for t in a)
    assert a == writings(house, [0, 1, 2, 3, 4], 0.0, seeds=range(20))  # same seed, same text
    assert a[0] != a[1]  # another seed, other text


def hallway_with_doors(third_door_lateral: float = 1.0) -> HouseTasks:
    """A straight hallway walked north from y = 0 to y = 9, with doors 1 m to the left at y = 3 and 6 and a third
    one beside the goal (at a lateral offset that makes it certain or doubtful)."""
    vps = [(0, 0), (0, 3.1), (0, 6.1), (0, 9)]
    doors = [(-1.0, 1.5), (-1.0, 4.5), (-third_door_lateral, 9.0)]
    objects = [("door", 0, xy, WHITE, (1.0, 0.16, 2.1)) for xy in doors]
    return make_house(vps, [(0, 1), (1, 2), (2, 3)], [0, 0, 0, 0], objects, ["hallway"])


def test_counting_doors_is_true():
    house = hallway_with_doors()
    route = Route(house, [0, 1, 2, 3], 0.0, Referrer(house, np.random.default_rng(0)))
    assert [p.obj for p in route.side_passes("door", "left")] == [0, 1]
    assert route.countable("door") and not route.side_passes("door", "right")
    said = " ".join(t for texts in writings(house, [0, 1, 2, 3], 0.0, seeds=range(60)) for t in texts).lower()
    counts = re.findall(r"\b(one|two|three|four|a pair of|a couple of) doors\b", said)
    ordinals = re.findall(r"\b(first|second|third|fourth|fifth) door\b", said)
    assert counts and set(counts) <= {"two", "a pair of", "a couple of"}
    assert ordinals and set(ordinals) == {"third"}  # the goal is at the third door on the left


def test_no_count_where_a_door_is_doubtful():
    house = hallway_with_doors()
    house.object_centers[1, :2] = (-0.3, 4.5)  # too close to the walked line to say on which side it is
    route = Route(house, [0, 1, 2, 3], 0.0, Referrer(house, np.random.default_rng(0)))
    assert not route.countable("door")
    said = " ".join(t for texts in writings(house, [0, 1, 2, 3], 0.0) for t in texts).lower()
    assert not re.search(r"\b(two|three|pair of|couple of) doors\b|\b(first|second|third) door\b", said)


def two_chairs(second_colour) -> HouseTasks:
    """A bedroom with two fabric chairs (one by the window) and a hallway to reach it from."""
    vps = [(0, -3), (0, 0), (0, 2)]
    objects = [
        ("chair", 1, (1.0, 3.0), RED, (0.5, 0.5, 0.9)),
        ("chair", 1, (-2.0, 1.0), second_colour, (0.5, 0.5, 0.9)),
        ("window", 1, (1.2, 4.0), WHITE, (1.2, 0.06, 1.2)),
        ("bed", 1, (-2.5, 3.5), WHITE, (1.6, 2.0, 1.0)),
    ]
    return make_house(vps, [(0, 1), (1, 2)], [0, 1, 1], objects, ["hallway", "bedroom"])


PLACE = ("closest", "nearest", "next to", "by the", "beside", "right by", "furthest", "farthest", "between")


@pytest.mark.parametrize("second, colour_tells", [(BLUE, True), (RED, False)])
def test_an_ambiguous_target_is_singled_out(second, colour_tells):
    """Two chairs in one room: the target is named by its colour where that tells them apart, else by where it
    stands; never by a colour both share."""
    house = two_chairs(second)
    assert "the chair" not in Referrer(house, np.random.default_rng(0)).objects(0)
    items = sample_reverie(house, np.random.default_rng(1), 6, 0, language="grammar")
    short = [s.lower() for it in items if it.obj_id == 0 for s in it.instructions]
    red = tuple(COLOUR_WORDS["red"])
    assert short and all(any(m in s for m in PLACE + (red if colour_tells else ())) for s in short), short
    assert colour_tells or not any(r in s for s in short for r in red), short
    assert all(len(it.instructions) == 3 == len(set(it.instructions)) == len(it.instructions_l) for it in items)


def test_twin_rooms_are_told_apart():
    vps = [(0, 0), (3, 0), (-3, 0)]
    objects = [("desk", 1, (3.5, 1.0), WHITE, (1.2, 0.6, 0.75)), ("bed", 2, (-3.5, 1.0), WHITE, (1.6, 2.0, 1.0))]
    house = make_house(vps, [(0, 1), (0, 2)], [0, 1, 2], objects, ["hallway", "bedroom", "bedroom"])
    for room in (1, 2):
        names = Referrer(house, np.random.default_rng(0)).rooms(room)
        assert names and "the bedroom" not in names
    assert any("desk" in n for n in Referrer(house, np.random.default_rng(0)).rooms(1))


def test_climbing_a_storey_is_said_upwards():
    vps = [(0, 0), (0, 2), (2, 2), (2, 4)]
    house = make_house(vps, [(0, 1), (1, 2), (2, 3)], [0, 0, 1, 1], [], ["hallway", "bedroom"], levels=[0, 1])
    said = [" ".join(t).lower() for t in writings(house, [0, 1, 2, 3], 0.0)]
    up = ("up the stairs", "upstairs", "climb", "ascend", "staircase up", "go up to", "up the steps")
    assert all(any(u in s for u in up) for s in said)
    assert not any(d in s for s in said for d in ("downstairs", "down the stairs", "descend", "down to"))


def test_unknown_language_raises():
    house = corridor_turning(1.0)
    with pytest.raises(ValueError, match="templates, grammar"):
        sample_r2r(house, np.random.default_rng(0), 1, 0, language="speaker")
    with pytest.raises(ValueError, match="templates, grammar"):
        sample_reverie(house, np.random.default_rng(0), 1, 0, language="poetry")


def _vocabulary(root) -> set[str]:
    w = WorldPaths(root)
    texts = []
    for split in ("train", "val_seen", "val_unseen", "test"):
        texts += [s for it in read_r2r(w.task("R2R", split)) for s in it.instructions]
        texts += [s for it in read_reverie(w.task("REVERIE", split)) for s in it.instructions + it.instructions_l]
    return {t for s in texts for t in re.findall(r"[a-z]+", s.lower())}


def test_synth_world_with_the_grammar(tmp_path):
    cfg = SynthConfig(houses=2, seed=0, width=32, height=24, r2r_paths_per_house=8, reverie_paths_per_house=4)
    synth_world(tmp_path / "grammar", SynthConfig(**{**cfg.__dict__, "language": "grammar"}), workers=1, progress=False)
    synth_world(tmp_path / "templates", cfg, workers=1, progress=False)
    grammar, templates = _vocabulary(tmp_path / "grammar"), _vocabulary(tmp_path / "templates")
    assert len(grammar) > 2 * len(templates), (len(grammar), len(templates))
    items = read_r2r(WorldPaths(tmp_path / "grammar").task("R2R", "train"))
    assert items and all(len(set(it.instructions)) == 3 for it in items)


def test_indefinite_articles_agree(bench_world):
    """'an office', never 'a office': every 'a' of the benchmark world's instructions precedes a consonant sound
    ('a u-turn' is right)."""
    w = WorldPaths(bench_world)
    texts = [t for split in ("train", "val_seen", "val_unseen") for it in read_r2r(w.task("R2R", split))
             for t in it.instructions]
    wrong = [t for t in texts if re.search(r"\ba ([aeio]|u(?!-turn))", t.lower())]
    assert texts and not wrong, wrong[:3]
