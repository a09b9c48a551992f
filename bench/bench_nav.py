"""Navigation speed: env steps/s at batch 64 against a trivial policy's training step, graph solving, evaluation.

Builds a toy world of real-scan size (default 10 scans of 10 x 12 = 120 viewpoints, the Matterport average is
about 117) in a temporary folder and prints:

- all-pairs shortest paths per scan: scipy (what the env uses) vs networkx all_pairs_dijkstra (the official code);
- env steps/s for a batch of 64 episodes (random moves), and the share of a training step the env would take
  next to a small torch MLP scoring the candidates (forward + backward): an upper bound, a real policy is heavier;
- the time to evaluate a full split (3 instructions per path), per instruction;
- peak resident memory of the process.

Run: ``.venv/bin/python bench/bench_nav.py [--scans 10 --paths 80]``.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time

import networkx as nx
import numpy as np
import torch

from bsg.nav.baselines import RandomAgent, run_baseline
from bsg.nav.data import load_episodes
from bsg.nav.env import NavEnv
from bsg.nav.evaluate import evaluate
from bsg.nav.graph import ScanGraph
from bsg.nav.submission import parse_submission
from bsg.nav.toy import write_toy_world
from bsg.nav.world import NavWorld
from m3d2.io.connectivity import nav_graph, read_connectivity


def bench_graphs(world: NavWorld, scans: list[str]) -> None:
    nodes = [read_connectivity(world.paths.connectivity(s)) for s in scans]
    t0 = time.perf_counter()
    for scan, ns in zip(scans, nodes):
        ScanGraph.from_nodes(scan, ns)
    ours = (time.perf_counter() - t0) / len(scans)
    t0 = time.perf_counter()
    for ns in nodes:
        g = nav_graph(ns)
        dict(nx.all_pairs_dijkstra(g))
    theirs = (time.perf_counter() - t0) / len(scans)
    n = np.mean([sum(x.included for x in ns) for ns in nodes])
    print(f"graph solve ({n:.0f} viewpoints): scipy {1e3 * ours:.2f} ms/scan, networkx all_pairs_dijkstra "
          f"{1e3 * theirs:.2f} ms/scan ({theirs / ours:.1f}x slower)")


class CandidateMLP(torch.nn.Module):
    """A trivial policy: scores each candidate from its (feature, angle) vector. (B, K, D) -> (B, K)."""

    def __init__(self, dim: int = 768 + 4, hidden: int = 768):
        super().__init__()
        self.net = torch.nn.Sequential(torch.nn.Linear(dim, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


def _median_time(fn, blocks: int = 7, reps: int = 10) -> float:
    """Median over ``blocks`` of the mean time of ``reps`` calls (robust to other load on shared cores)."""
    times = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        times.append((time.perf_counter() - t0) / reps)
    return float(np.median(times))


def bench_env(world: NavWorld, episodes, batch: int, rounds: int) -> None:
    env = NavEnv(world, max_actions=15)
    agent = RandomAgent(seed=0, steps=15)
    rng = np.random.default_rng(0)
    per_round, steps, widest = [], 0, 0
    for _ in range(rounds):
        eps = [episodes[i] for i in rng.choice(len(episodes), size=batch, replace=False)]
        took, n = 0.0, 0
        t0 = time.perf_counter()
        obs = env.reset(eps)
        took += time.perf_counter() - t0
        agent.reset(eps)
        while not obs.done.all():
            actions = agent.act(obs)
            t0 = time.perf_counter()
            obs = env.step(actions)
            took += time.perf_counter() - t0
            n += 1
            widest = max(widest, obs.cand_mask.shape[1])
        per_round.append(took / n)
        steps += n
    per_step = float(np.median(per_round))
    print(f"env: {steps} batched steps of {batch} episodes (reset included), median {1e3 * per_step:.3f} ms/step -> "
          f"{1 / per_step:.0f} batch-steps/s, {batch / per_step:.0f} episode-steps/s")

    torch.set_num_threads(1)  # one core, like the env: stable numbers on shared machines
    model = CandidateMLP()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    x = torch.randn(batch, widest, 768 + 4)
    target = torch.zeros(batch, dtype=torch.long)

    def train_step():
        loss = torch.nn.functional.cross_entropy(model(x), target)
        loss.backward()
        opt.step()
        opt.zero_grad()

    def infer():
        with torch.no_grad():
            model(x)

    train_step()
    policy = _median_time(train_step)
    forward = _median_time(infer)
    print(f"trivial policy (MLP 772-768-1 on {batch} x {widest} candidates, {torch.get_num_threads()} threads): "
          f"forward {1e3 * forward:.3f} ms, forward+backward+Adam {1e3 * policy:.3f} ms")
    print(f"env share of a training step: {100 * per_step / (per_step + policy):.1f}% "
          f"(of an inference step: {100 * per_step / (per_step + forward):.1f}%)")


def bench_eval(root: str, world: NavWorld, split: str) -> None:
    episodes = load_episodes(world, "r2r", split)
    entries = run_baseline(root, "random", "r2r", split, seed=0)
    preds = parse_submission(entries)
    evaluate(world, episodes[:10], preds[:10])  # warm caches
    t0 = time.perf_counter()
    evaluate(world, episodes, preds)
    took = time.perf_counter() - t0
    t0 = time.perf_counter()
    fresh = NavWorld(root)
    evaluate(fresh, load_episodes(fresh, "r2r", split), preds)
    cold = time.perf_counter() - t0
    print(f"evaluate {split}: {len(episodes)} instructions in {took:.3f} s ({1e6 * took / len(episodes):.0f} us each); "
          f"with loading and solving the graphs {cold:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=10)
    parser.add_argument("--rows", type=int, default=10)
    parser.add_argument("--cols", type=int, default=12)
    parser.add_argument("--paths", type=int, default=80, help="R2R paths per scan and split")
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--rounds", type=int, default=20)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as root:
        t0 = time.perf_counter()
        scans = write_toy_world(root, n_scans=args.scans, rows=args.rows, cols=args.cols, paths_per_split=args.paths,
                                splits=("train", "val_unseen"))
        print(f"toy world: {args.scans} scans x {args.rows * args.cols} viewpoints, {args.paths} paths per scan and "
              f"split, written in {time.perf_counter() - t0:.1f} s")
        world = NavWorld(root)
        bench_graphs(world, scans)
        episodes = load_episodes(world, "r2r", "train")
        bench_env(world, episodes, args.batch, args.rounds)
        bench_eval(root, world, "val_unseen")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {peak:.0f} MiB")


if __name__ == "__main__":
    main()
