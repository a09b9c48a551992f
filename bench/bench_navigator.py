"""Navigator speed: one training step (teacher + student forcing) and greedy inference, and where the time goes.

On a toy world of real-scan size (10 x 12 = 120 viewpoints per scan, bsg.nav.toy) with random feature stores of the
demo's sizes (BEV 121 x 128, 18 panoramic views x 128), the nav_demo model (hidden 128) runs batches of 8 episodes
and prints, per policy step (one decision for the batch):

- milliseconds per step of a training rollout (forward; the backward pass is timed per optimiser step) and of
  greedy inference, and the share spent in the environment, the feature stores, the model (text, view and BEV
  encoders, the step) and the rest ("maps and inputs"), split into the input assembly (``Agent._inputs`` less the
  model and stores it calls: map updates, node features, distances, pooling weights) and the rollout's own
  bookkeeping (demonstrator, losses, actions);
- the same env steps driven by the forward baseline (the env-only cost, run in the same process) as the baseline;
- the peak resident memory of the process (training included).

Then the cost of one training episode (teacher + student forcing + backward, ``NavObjective`` as ``train-nav`` runs
it): its FLOPs (torch's ``FlopCounterMode``), their rate against a dense float32 matmul timed in the same process,
and CPU-seconds per episode of this checkout against ``--baseline`` (a git revision, default the previous commit,
checked out into a temporary worktree): each in its own process on the same world and model, alternating rounds,
the median per side (``--cost-rounds``; 0 skips the comparison).

One untimed warm-up rollout runs first (``--no-warmup`` to time the first one too: torch's one-time set-up then
lands in "maps and inputs"). ``--branch pano`` / ``bsg`` times one branch (the model's ablations).

Run: ``.venv/bin/python bench/bench_navigator.py [--batch 8 --rounds 3 --threads 1 --branch full]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import zlib
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from bsg.nav.baselines import ForwardAgent
from bsg.nav.data import load_episodes
from bsg.nav.env import NavEnv
from bsg.nav.toy import write_toy_world
from bsg.nav.world import NavWorld
from bsg.navigator.agent import Agent, Stores
from bsg.navigator.config import load_config
from bsg.navigator.engine import NavObjective, build_navigator, make_tokenizer, store_dims

REPO = Path(__file__).resolve().parents[1]

TIMES: dict[str, float] = defaultdict(float)


def timed(name, fn):
    def wrapper(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            TIMES[name] += time.perf_counter() - t0

    return wrapper


class RandomStore:
    def __init__(self, world, shape, angles=None):
        self.cell_centres = np.stack(
            np.meshgrid((np.arange(11) + 0.5) / 11 * 10 - 5, (np.arange(11) + 0.5) / 11 * 10 - 5), -1
        ).reshape(-1, 2)
        self._f = {
            (s, v): np.random.default_rng(zlib.crc32(f"{s}{v}".encode())).normal(size=shape).astype(np.float16)
            for s in world.scans()
            for v in world.graph(s).ids
        }
        self._angles = angles

    def keys(self):
        return self._f.keys()

    def get(self, scan, vp):
        return self._f[(scan, vp)]

    def angles(self, scan, vp):
        return self._angles


def bench_setup(root: str, batch: int, rounds: int, branch: str = "full"):
    """The toy world, random stores, the nav_demo model and its agent: (agent, cfg, env, batches)."""
    write_toy_world(root, n_scans=2, rows=10, cols=12, paths_per_split=20, splits=("train",))
    world = NavWorld(root)
    episodes = load_episodes(world, "r2r", "train")
    angles = np.stack([np.tile(np.arange(6) * np.pi / 3, 3), np.repeat([-0.5, 0.0, 0.5], 6)], -1)
    bev, pano = RandomStore(world, (121, 128)), RandomStore(world, (18, 128), angles)
    stores = Stores(bev=bev, pano=pano)
    cfg = load_config("nav_demo", [f"policy.branch={branch}"])
    tok = make_tokenizer(cfg, episodes)
    torch.manual_seed(0)
    model = build_navigator(cfg, tok.vocab_size, store_dims(stores))
    env = NavEnv(world, max_actions=16)
    agent = Agent(model, cfg, env, tok, stores, torch.device("cpu"), False, 15)
    batches = [episodes[(i * batch) % (len(episodes) - batch + 1) :][:batch] for i in range(rounds)]
    return agent, cfg, env, batches


def training_cost(batch: int, rounds: int) -> dict:
    """CPU-seconds per training episode (TF + SF rollouts and backward of ``rounds`` batches, after one warm-up
    batch) of the ``bsg`` this process imports; run with one thread."""
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as root:
        agent, cfg, _, batches = bench_setup(root, batch, rounds + 1)
        objective = NavObjective(agent.model, agent, cfg, False)
        torch.manual_seed(0)
        objective(batches[0], None)[0].backward()
        t0 = time.process_time()
        for b in batches[1:]:
            objective(b, None)[0].backward()
        cpu = time.process_time() - t0
    return {"cpu_s_per_episode": cpu / (rounds * batch), "bsg": str(Path(sys.modules["bsg"].__file__).parent)}


def flops_per_episode(agent, cfg, batch) -> float:
    """FLOPs of one training batch (TF + SF + backward) per episode."""
    from torch.utils.flop_counter import FlopCounterMode

    objective = NavObjective(agent.model, agent, cfg, False)
    with FlopCounterMode(display=False) as counter:
        objective(batch, None)[0].backward()
    agent.model.zero_grad(set_to_none=True)
    return counter.get_total_flops() / len(batch)


def matmul_rate(n: int = 512, seconds: float = 1.0) -> float:
    """Dense float32 matmul FLOP/s of this process (n x n by n x n, the threads torch has)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t0, k = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        a @ b
        k += 1
    return 2 * n**3 * k / (time.perf_counter() - t0)


def compare_training_cost(baseline: str, batch: int, rounds: int, cost_rounds: int) -> None:
    """Print CPU-seconds per training episode of this checkout and of ``baseline`` (alternating subprocesses)."""
    rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", baseline], check=True,
                         capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--", "bsg"],
                           capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q", str(tree), rev], check=True)
        try:
            found: dict[str, list[float]] = {"this checkout": [], rev: []}
            for _ in range(cost_rounds):
                for label, path in (("this checkout", REPO), (rev, tree)):
                    env = {**os.environ, "PYTHONPATH": str(path), "OMP_NUM_THREADS": "1"}
                    out = subprocess.run(
                        [sys.executable, __file__, "--measure-training", "--batch", str(batch), "--rounds",
                         str(rounds)], env=env, check=True, capture_output=True, text=True,
                    ).stdout
                    got = json.loads(out.strip().splitlines()[-1])
                    if Path(got["bsg"]).resolve() != (path / "bsg").resolve():
                        raise SystemExit(f"the {label} measurement imported bsg from {got['bsg']}, not {path}")
                    found[label].append(got["cpu_s_per_episode"])
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=False)
    now, then = (statistics.median(found[k]) for k in ("this checkout", rev))
    subject = subprocess.run(["git", "-C", str(REPO), "log", "-1", "--format=%s", rev],
                             capture_output=True, text=True).stdout.strip()[:60]
    print(
        f"CPU-seconds per training episode (TF + SF + backward, batch {batch}, 1 thread, median of {cost_rounds} "
        f"alternating processes): this checkout{' (uncommitted changes)' if dirty else ''} {now:.3f} s, {rev} "
        f"({subject}) {then:.3f} s: {then / now:.2f}x fewer"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--branch", default="full", choices=("full", "pano", "bsg"))
    parser.add_argument("--no-warmup", action="store_true", help="time the first rollout (one-time set-up) too")
    parser.add_argument("--baseline", default="HEAD~1", help="git revision to compare the training cost with")
    parser.add_argument("--cost-rounds", type=int, default=3, help="processes per side for the training cost")
    parser.add_argument("--measure-training", action="store_true", help=argparse.SUPPRESS)  # one side's process
    args = parser.parse_args()
    if args.measure_training:
        print(json.dumps(training_cost(args.batch, args.rounds)))
        return
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as root:
        agent, cfg, env, batches = bench_setup(root, args.batch, args.rounds, args.branch)
        model = agent.model
        if args.branch == "full":
            flops = flops_per_episode(agent, cfg, batches[0])
        for s in (agent.stores.bev, agent.stores.pano):
            s.get = timed("stores", s.get)
        for name in ("step", "encode_bev", "encode_views", "encode_text"):
            setattr(model, name, timed("model", getattr(model, name)))
        env.step, env.reset = timed("env", env.step), timed("env", env.reset)
        inputs = agent._inputs

        def assembly(*a, **k):  # Agent._inputs less the model and stores calls inside it
            inner, t0 = TIMES["model"] + TIMES["stores"], time.perf_counter()
            try:
                return inputs(*a, **k)
            finally:
                TIMES["inputs"] += time.perf_counter() - t0 - (TIMES["model"] + TIMES["stores"] - inner)

        agent._inputs = assembly
        if not args.no_warmup:
            agent.rollout(batches[0], "sample")["loss"].backward()

        # baseline: the forward agent through the same env (env cost only)
        t0, steps = time.perf_counter(), 0
        fwd = ForwardAgent(steps=15)
        for b in batches:
            obs = env.reset(b)
            fwd.reset(b)
            while not obs.done.all():
                obs = env.step(fwd.act(obs))
                steps += 1
        base_ms = 1000 * (time.perf_counter() - t0) / steps
        for mode in ("sample", "argmax"):
            TIMES.clear()
            t0, steps, backward = time.perf_counter(), 0, 0.0
            for b in batches:
                with torch.set_grad_enabled(mode != "argmax"):
                    out = agent.rollout(b, mode)
                steps += out["steps"] / len(b)
                if mode != "argmax":
                    tb = time.perf_counter()
                    out["loss"].backward()
                    backward += time.perf_counter() - tb
            total = time.perf_counter() - t0 - backward
            ms = 1000 * total / steps
            rest = total - TIMES["env"] - TIMES["stores"] - TIMES["model"]
            label = "training (student forcing)" if mode == "sample" else "greedy inference"
            print(
                f"{label}: {ms:.1f} ms per policy step of {args.batch} episodes = {ms / base_ms:.1f}x the "
                f"forward baseline's {base_ms:.2f} ms; env {100 * TIMES['env'] / total:.1f} %, stores "
                f"{100 * TIMES['stores'] / total:.1f} %, model {100 * TIMES['model'] / total:.1f} %, maps and "
                f"inputs {100 * rest / total:.1f} % (input assembly {100 * TIMES['inputs'] / total:.1f} %, "
                f"rollout bookkeeping {100 * (rest - TIMES['inputs']) / total:.1f} %)"
                + (f"; backward {1000 * backward / len(batches):.0f} ms per rollout" if backward else "")
            )
        if args.branch == "full":
            t0 = time.process_time()
            NavObjective(model, agent, cfg, False)(batches[0], None)[0].backward()
            rate = flops * len(batches[0]) / (time.process_time() - t0)
            dense = matmul_rate()
            print(
                f"training episode (TF + SF + backward): {flops / 1e9:.2f} GFLOP, run at {rate / 1e9:.1f} GFLOP/s "
                f"= {100 * rate / dense:.0f} % of a dense 512^3 float32 matmul's {dense / 1e9:.1f} GFLOP/s "
                f"({args.threads} thread{'s' if args.threads > 1 else ''})"
            )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"branch {args.branch}, threads {args.threads}, parameters {sum(p.numel() for p in model.parameters()):,}; "
        f"peak RSS {peak:.0f} MiB"
    )
    if args.cost_rounds > 0 and args.branch == "full":
        compare_training_cost(args.baseline, args.batch, args.rounds, args.cost_rounds)


if __name__ == "__main__":
    main()
