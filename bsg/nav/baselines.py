"""``bsg baseline``: reference agents run through :class:`~bsg.nav.env.NavEnv`, written as a submission.

- ``stop``: stops at the start (the floor on every metric but OSR from start).
- ``random``: ``steps`` moves to uniformly random navigable neighbours, then stops.
- ``forward``: ``steps`` moves to the neighbour closest to straight ahead, then stops (walks "forward").
- ``shortest``: the oracle: walks a shortest path to the goal, the reference path itself whenever the reference is
  a shortest path (R2R, REVERIE), so SR = SPL = nDTW = 1 exactly there; on R4R it scores SR = SPL = 1 and shows
  how far a shortest path is from the long reference. It is given the action budget its path needs.

For REVERIE the oracle predicts the target object; the other agents a uniformly random object visible from
where they stop (-1 when none is). Random choices use one generator per instruction seeded by
``(seed, crc32(instr_id))``, so results do not depend on batching.
"""

from __future__ import annotations

import argparse
import math
import zlib
from collections.abc import Sequence

import numpy as np
from tqdm import tqdm

from bsg.nav.data import Episode, add_task_arguments, get_spec, load_episodes
from bsg.nav.env import NavEnv, NavObservation
from bsg.nav.submission import write_submission
from bsg.nav.world import NavWorld
from m3d2.errors import InputError

AGENTS = ("stop", "random", "forward", "shortest")


def episode_rng(seed: int, instr_id: str, stream: int = 0) -> np.random.Generator:
    """The generator of one instruction, independent of batch composition and order."""
    return np.random.default_rng([seed, zlib.crc32(instr_id.encode("utf-8")), stream])


class StopAgent:
    """Stops immediately."""

    def reset(self, episodes: Sequence[Episode]) -> None:
        self._n = len(episodes)

    def act(self, obs: NavObservation) -> list[str | None]:
        return [None] * len(obs)


class RandomAgent:
    """``steps`` uniformly random moves to navigable neighbours, then stop."""

    def __init__(self, seed: int = 0, steps: int = 5):
        self.seed, self.steps = seed, steps

    def reset(self, episodes: Sequence[Episode]) -> None:
        self._rngs = [episode_rng(self.seed, ep.instr_id) for ep in episodes]

    def act(self, obs: NavObservation) -> list[str | None]:
        out: list[str | None] = []
        for b, cands in enumerate(obs.cand_viewpoints):
            if obs.done[b] or obs.steps[b] >= self.steps or not cands:
                out.append(None)
            else:
                out.append(cands[int(self._rngs[b].integers(len(cands)))])
        return out


class ForwardAgent:
    """``steps`` moves to the candidate with the smallest absolute relative heading, then stop."""

    def __init__(self, steps: int = 5):
        self.steps = steps

    def reset(self, episodes: Sequence[Episode]) -> None:
        self._n = len(episodes)

    def act(self, obs: NavObservation) -> list[str | None]:
        turn = np.where(obs.cand_mask, np.abs(obs.cand_heading), np.inf)  # (B, K)
        out: list[str | None] = []
        for b, cands in enumerate(obs.cand_viewpoints):
            if obs.done[b] or obs.steps[b] >= self.steps or not cands:
                out.append(None)
            else:
                out.append(cands[int(np.argmin(turn[b]))])
        return out


def oracle_plan(world: NavWorld, ep: Episode) -> list[str]:
    """The oracle's walk: the reference path if it is a shortest path, else the graph's shortest path."""
    graph = world.graph(ep.scan)
    ref = graph.indices(ep.path)
    shortest = float(graph.dist[ref[0], ref[-1]])
    if math.isclose(graph.path_length(ref), shortest, rel_tol=1e-9):
        return list(ep.path)
    return [graph.ids[i] for i in graph.shortest_path(ref[0], ref[-1])]


class ShortestAgent:
    """The shortest-path oracle (see the module docstring)."""

    def __init__(self, world: NavWorld):
        self.world = world

    def reset(self, episodes: Sequence[Episode]) -> None:
        for ep in episodes:
            if not ep.has_goal:
                raise InputError(f"instruction {ep.instr_id}: the shortest-path oracle needs a goal (test split?)")
        self._plans = [oracle_plan(self.world, ep) for ep in episodes]
        self._at = [0] * len(episodes)

    def act(self, obs: NavObservation) -> list[str | None]:
        out: list[str | None] = []
        for b, plan in enumerate(self._plans):
            k = self._at[b]
            if obs.done[b] or k + 1 >= len(plan):
                out.append(None)
            else:
                self._at[b] = k + 1
                out.append(plan[k + 1])
        return out


def build_agent(name: str, world: NavWorld, seed: int = 0, steps: int = 5):
    if name == "stop":
        return StopAgent()
    if name == "random":
        return RandomAgent(seed=seed, steps=steps)
    if name == "forward":
        return ForwardAgent(steps=steps)
    if name == "shortest":
        return ShortestAgent(world)
    raise InputError(f"unknown agent '{name}' (choose from {', '.join(AGENTS)})")


def rollout(env: NavEnv, agent, episodes: Sequence[Episode], batch_size: int = 64) -> list[dict]:
    """Run ``agent`` on ``episodes`` in batches until every episode stops; submission entries in episode order."""
    out: list[dict] = []
    for start in tqdm(range(0, len(episodes), batch_size), desc="rollout", unit="batch", disable=None, leave=False):
        batch = episodes[start : start + batch_size]
        obs = env.reset(batch)
        agent.reset(batch)
        while not obs.done.all():
            obs = env.step(agent.act(obs))
        out.extend(env.submission())
    return out


def predict_objects(world: NavWorld, agent_name: str, episodes: Sequence[Episode], entries: list[dict],
                    seed: int = 0) -> None:
    """Add ``predObjId`` to REVERIE entries (the target for the oracle, else a random visible object)."""
    for ep, entry in zip(episodes, entries):
        if agent_name == "shortest":
            entry["predObjId"] = int(ep.obj_id)
            continue
        seen = world.visible_objects(ep.scan, entry["trajectory"][-1][0])
        entry["predObjId"] = int(seen[episode_rng(seed, ep.instr_id, 1).integers(len(seen))]) if seen else -1


def run_baseline(data, agent_name: str, dataset: str, split: str, *, seed: int = 0, steps: int = 5,
                 batch_size: int = 64, max_actions: int | None = None) -> list[dict]:
    """Submission entries of a baseline agent on one split (see the module docstring)."""
    spec = get_spec(dataset)
    world = NavWorld(data)
    episodes = load_episodes(world, dataset, split)
    agent = build_agent(agent_name, world, seed=seed, steps=steps)
    budget = max_actions or spec.max_actions
    if agent_name == "shortest":
        budget = max([budget] + [len(oracle_plan(world, ep)) - 1 for ep in episodes if ep.has_goal])
    entries = rollout(NavEnv(world, max_actions=budget), agent, episodes, batch_size)
    if spec.object_goal:
        predict_objects(world, agent_name, episodes, entries, seed)
    return entries


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--agent", required=True, choices=AGENTS, help="baseline agent")
    add_task_arguments(parser)
    parser.add_argument("-o", "--out", required=True, help="submission JSON to write")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random choices (default 0)")
    parser.add_argument("--steps", type=int, default=5, help="moves of the random / forward agents (default 5)")
    parser.add_argument("--batch-size", type=int, default=64, help="episodes per environment batch (default 64)")
    parser.add_argument("--max-actions", type=int, help="action budget (default: 15 for R2R/REVERIE, 30 for R4R)")


def run(args: argparse.Namespace) -> int:
    if args.steps < 0 or args.batch_size < 1:
        raise InputError("--steps must be >= 0 and --batch-size >= 1")
    entries = run_baseline(args.data, args.agent, args.dataset, args.split, seed=args.seed, steps=args.steps,
                           batch_size=args.batch_size, max_actions=args.max_actions)
    write_submission(args.out, entries)
    print(f"{args.agent} on {args.dataset} {args.split}: {len(entries)} trajectories -> {args.out}")
    return 0
