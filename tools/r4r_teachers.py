#!/usr/bin/env python3
"""How R4R's demonstrators walk and correct a student that errs, without a model: per teacher (policy.path_teacher)
the paths walked in the map's action space, scored against the reference (nDTW, TL, SR), with the actions they
take (stop included) and how often the budget runs out before a stop.

    tools/r4r_teachers.py --data WORLD [--split val_unseen] [--errors 0 0.2 0.4] [--episodes 300] [--seed 0]

Each episode starts at the reference path's first node; at every step the map grows by the current node's
neighbours (as the agent's does), the teacher names its target (``demonstrator_target``) and the student takes it,
or with probability ``--errors`` an unvisited map node drawn at random; moving to a map node walks the shortest
path there. The action budget is R4R's (2 x 15). ``bsg make-r4r --data WORLD`` writes the R4R task files first.
"""

from __future__ import annotations

try:
    import bsg  # noqa: F401
except ModuleNotFoundError:  # run from a shell without the venv: re-run with the repository's .venv
    from _venv import rerun_with_repo_venv

    rerun_with_repo_venv("bsg")

import argparse  # noqa: E402
import random  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

from bsg.nav.data import load_episodes  # noqa: E402
from bsg.nav.metrics import MARGIN, ndtw  # noqa: E402
from bsg.nav.world import NavWorld  # noqa: E402
from bsg.navigator.agent import demonstrator_target  # noqa: E402
from bsg.navigator.topomap import TopoMap  # noqa: E402
from m3d2.errors import InputError  # noqa: E402

TEACHERS = ("nearest", "ordered")
BUDGET = 30  # R4R's actions: policy.max_actions 15, twice for R4R's paths


def walk(world: NavWorld, ep, teacher: str, error: float, rng: random.Random) -> tuple[float, ...]:
    """(nDTW, TL in metres, success, actions taken, whether the budget ran out) of one episode walked by
    ``teacher`` with a student erring at rate ``error``."""
    graph = world.graph(ep.scan)
    ref = graph.indices(ep.path)
    tmap, cur, walked, actions, stopped = TopoMap(), ref[0], [ref[0]], 0, False
    for t in range(BUDGET):
        nb = graph.neighbours(cur)
        here, _ = tmap.visit(graph.ids[cur], graph.positions[cur], t + 1, [graph.ids[k] for k in nb],
                             graph.positions[nb])
        action = demonstrator_target(ep, graph, tmap, here, True, teacher)
        frontier = [i + 1 for i, seen in enumerate(tmap.visited) if not seen]
        if frontier and rng.random() < error:
            action = rng.choice(frontier)
        actions += 1
        if action == 0:
            stopped = True
            break
        dest = graph.index[tmap.ids[action - 1]]
        walked += graph.shortest_path(cur, dest)[1:]
        cur = dest
    success = float(graph.dist[cur, ref[-1]] <= MARGIN)  # within 3 m of the goal, as SR
    return ndtw(graph.dist, walked, ref), graph.path_length(walked), success, actions, float(not stopped)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="world folder with tasks/R4R_<split>.json ('bsg make-r4r')")
    parser.add_argument("--split", default="val_unseen", help="R4R split (default val_unseen)")
    parser.add_argument("--errors", nargs="+", type=float, default=[0.0, 0.2, 0.4], help="student error rates")
    parser.add_argument("--episodes", type=int, default=300, help="episodes drawn from the split (default 300)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draw and of the errors")
    args = parser.parse_args()
    try:
        world = NavWorld(args.data)
        episodes = load_episodes(world, "r4r", args.split)
    except (InputError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if any(not 0.0 <= e <= 1.0 for e in args.errors) or args.episodes < 1:
        print("error: --errors must lie in [0, 1] and --episodes be >= 1", file=sys.stderr)
        return 2
    episodes = random.Random(args.seed).sample(episodes, min(args.episodes, len(episodes)))
    ref_len = np.mean([world.graph(ep.scan).path_length(world.graph(ep.scan).indices(ep.path)) for ep in episodes])
    print(f"R4R {args.split}: {len(episodes)} episodes, reference paths {ref_len:.1f} m on average")
    print("| student errors | teacher | nDTW | TL (m) | SR | actions | budget spent (%) |")
    print("|---|---|---|---|---|---|---|")
    for error in args.errors:
        for teacher in TEACHERS:
            rng = random.Random(args.seed)
            scores = np.array([walk(world, ep, teacher, error, rng) for ep in episodes])
            ndtw_, tl, sr, actions, spent = scores.mean(axis=0)
            print(f"| {100 * error:.0f} % | {teacher} | {100 * ndtw_:.1f} | {tl:.1f} | {100 * sr:.1f} | {actions:.1f} "
                  f"| {100 * spent:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
