"""R2R and REVERIE tasks for a generated house: shortest paths between viewpoints, worded in one of the
instruction languages (the templates of :mod:`m3d2.synth.instructions` or :mod:`m3d2.synth.grammar`)."""

from __future__ import annotations

import networkx as nx
import numpy as np

from m3d2.annotations import class_by_mpcat40
from m3d2.io.tasks import R2RItem, ReverieItem
from m3d2.synth.catalog import KINDS
from m3d2.synth.grammar.writer import Writer
from m3d2.synth.instructions import Describer, HouseTasks, r2r_instructions, reverie_instructions

LANGUAGES = ("templates", "grammar")


def _check_language(language: str) -> None:
    if language not in LANGUAGES:
        raise ValueError(f"unknown instruction language {language!r}: expected one of {', '.join(LANGUAGES)}")


def _sample_paths(
    house: HouseTasks,
    rng,
    count: int,
    min_hops=3,
    max_hops=6,
    goals=None,
    starts=None,
    min_distance=3.0,
    max_distance=float("inf"),
):
    """Up to ``count`` distinct shortest paths (lists of viewpoint indices) of ``min_hops..max_hops`` edges and
    ``min_distance..max_distance`` metres, between random included nodes (or the given ``starts`` / ``goals``)."""
    lengths = dict(nx.all_pairs_dijkstra_path_length(house.graph))
    nodes = sorted(house.graph.nodes) if starts is None else sorted(starts)
    paths, seen = [], set()
    if not nodes:
        return paths
    for _ in range(count * 30):
        if len(paths) >= count:
            break
        s = nodes[rng.integers(len(nodes))]
        g = nodes[rng.integers(len(nodes))] if goals is None else goals[rng.integers(len(goals))]
        if s == g or (s, g) in seen or g not in lengths.get(s, {}):
            continue
        path = nx.dijkstra_path(house.graph, s, g)
        if not (min_hops <= len(path) - 1 <= max_hops) or not min_distance <= lengths[s][g] <= max_distance:
            continue
        seen.add((s, g))
        paths.append(path)
    return paths


def _distance(house: HouseTasks, path: list[int]) -> float:
    return float(sum(np.linalg.norm(house.positions[a] - house.positions[b]) for a, b in zip(path, path[1:])))


def sample_r2r(
    house: HouseTasks,
    rng,
    count: int,
    first_path_id: int,
    hops=(3, 6),
    distance=(3.0, float("inf")),
    language: str = "templates",
) -> list[R2RItem]:
    """``count`` R2R items of ``hops`` (min, max) edges and ``distance`` (min, max) metres, full entries
    (:func:`~m3d2.io.tasks.hide_goal` gives the test-split form). ``language``: "templates" (the fixed phrasings
    of :mod:`m3d2.synth.instructions`) or "grammar" (:mod:`m3d2.synth.grammar`)."""
    _check_language(language)
    if language == "grammar":
        write = Writer(house, rng).r2r
    else:
        write = lambda path, heading: r2r_instructions(house, path, heading, rng)  # noqa: E731
    items = []
    for k, path in enumerate(
        _sample_paths(house, rng, count, *hops, min_distance=distance[0], max_distance=distance[1])
    ):
        heading = float(rng.uniform(0, 2 * np.pi))
        instr = write(path, heading)
        vps = [house.names[v] for v in path]
        items.append(R2RItem(first_path_id + k, house.scan, vps, heading, instr, _distance(house, path)))
    return items


def sample_reverie(
    house: HouseTasks, rng, count: int, first_path_id: int, hops=(2, 6), language: str = "templates"
) -> list[ReverieItem]:
    """REVERIE items: a target object of the 17 classes, reached at the viewpoint that sees it from closest.
    ``language`` as in :func:`sample_r2r`."""
    _check_language(language)
    writer = Writer(house, rng) if language == "grammar" else None
    classes = class_by_mpcat40()
    targets = {}
    for vp, objs in house.seen.items():
        if not house.included[vp]:
            continue
        for obj in objs:
            name = house.object_names[obj]
            if name in KINDS and KINDS[name].mpcat40 in classes:
                d = np.linalg.norm(house.object_centers[obj] - house.positions[vp])
                if obj not in targets or d < targets[obj][1]:
                    targets[obj] = (vp, d)
    objs = sorted(targets)
    items = []
    desc = Describer(house, rng)
    for _ in range(count * 5):
        if len(items) >= count or not objs:
            break
        obj = objs[rng.integers(len(objs))]
        goal = targets[obj][0]
        blind = [v for v in house.graph.nodes if obj not in house.seen.get(v, {})]  # start out of sight
        paths = _sample_paths(house, rng, 1, *hops, goals=[goal], starts=blind)
        if not paths:
            continue
        path = paths[0]
        if language == "grammar":
            short, long = writer.reverie(path, obj)
        else:
            short, long = reverie_instructions(house, path, obj, desc, classes, rng)
        pid = first_path_id + len(items)
        vps = [house.names[v] for v in path]
        items.append(
            ReverieItem(
                pid,
                house.scan,
                vps,
                float(rng.uniform(0, 2 * np.pi)),
                short,
                _distance(house, path),
                obj_id=obj,
                id=f"{pid}_{obj}",
                instructions_l=long,
            )
        )
    return items
