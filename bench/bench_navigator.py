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

One untimed warm-up rollout runs first (``--no-warmup`` to time the first one too: torch's one-time set-up then
lands in "maps and inputs"). ``--branch pano`` / ``bsg`` times one branch (the model's ablations).

Run: ``.venv/bin/python bench/bench_navigator.py [--batch 8 --rounds 3 --threads 1 --branch full]``.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
import zlib
from collections import defaultdict

import numpy as np
import torch

from bsg.nav.baselines import ForwardAgent
from bsg.nav.data import load_episodes
from bsg.nav.env import NavEnv
from bsg.nav.toy import write_toy_world
from bsg.nav.world import NavWorld
from bsg.navigator.agent import Agent, Stores
from bsg.navigator.config import load_config
from bsg.navigator.engine import build_navigator, make_tokenizer, store_dims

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--branch", default="full", choices=("full", "pano", "bsg"))
    parser.add_argument("--no-warmup", action="store_true", help="time the first rollout (one-time set-up) too")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as root:
        write_toy_world(root, n_scans=2, rows=10, cols=12, paths_per_split=20, splits=("train",))
        world = NavWorld(root)
        episodes = load_episodes(world, "r2r", "train")
        angles = np.stack([np.tile(np.arange(6) * np.pi / 3, 3), np.repeat([-0.5, 0.0, 0.5], 6)], -1)
        bev, pano = RandomStore(world, (121, 128)), RandomStore(world, (18, 128), angles)
        for s in (bev, pano):
            s.get = timed("stores", s.get)
        stores = Stores(bev=bev, pano=pano)
        cfg = load_config("nav_demo", [f"policy.branch={args.branch}"])
        tok = make_tokenizer(cfg, episodes)
        torch.manual_seed(0)
        model = build_navigator(cfg, tok.vocab_size, store_dims(stores))
        for name in ("step", "encode_bev", "encode_views", "encode_text"):
            setattr(model, name, timed("model", getattr(model, name)))
        env = NavEnv(world, max_actions=16)
        env.step, env.reset = timed("env", env.step), timed("env", env.reset)
        agent = Agent(model, cfg, env, tok, stores, torch.device("cpu"), False, 15)
        inputs = agent._inputs

        def assembly(*a, **k):  # Agent._inputs less the model and stores calls inside it
            inner, t0 = TIMES["model"] + TIMES["stores"], time.perf_counter()
            try:
                return inputs(*a, **k)
            finally:
                TIMES["inputs"] += time.perf_counter() - t0 - (TIMES["model"] + TIMES["stores"] - inner)

        agent._inputs = assembly
        batches = [episodes[i * args.batch : (i + 1) * args.batch] for i in range(args.rounds)]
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
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"branch {args.branch}, threads {args.threads}, parameters {sum(p.numel() for p in model.parameters()):,}; "
        f"peak RSS {peak:.0f} MiB"
    )


if __name__ == "__main__":
    main()
