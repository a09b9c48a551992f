"""A short training run of the full navigator, pinned: its losses and logits must not move when the code is made
faster. ``python tests/navigator_pin.py`` writes ``tests/data/navigator_pin.json`` (only when the numbers are meant to
change); ``tests/test_navigator_pin.py`` compares a fresh run with it (relative 1e-5)."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from bsg.nav.data import load_episodes
from bsg.nav.env import NavEnv
from bsg.nav.toy import write_toy_world
from bsg.nav.world import NavWorld
from bsg.navigator.agent import Agent, Stores
from bsg.navigator.config import load_config
from bsg.navigator.engine import NavObjective, build_navigator, make_tokenizer, store_dims

sys.path.insert(0, str(Path(__file__).parent))
from nav_fixtures import TINY_NAVIGATOR, FakeBev, FakePano  # noqa: E402
from pretrain_fixtures import FakeObjects  # noqa: E402

PIN = Path(__file__).parent / "data" / "navigator_pin.json"
STEPS, BATCH = 3, 4


def pinned_run(dataset: str) -> dict:
    """Losses of ``STEPS`` SGD steps of teacher + student forcing on a toy world, then the greedy logits. Plain SGD:
    Adam's per-parameter normalisation turns the float noise of a near-zero gradient into a full step, so two
    equal computations that round differently end 1e-4 apart after three steps."""
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as root:
        write_toy_world(root, n_scans=2, rows=4, cols=5, paths_per_split=6)
        world = NavWorld(root)
        objects = FakeObjects(world) if dataset == "reverie" else None
        stores = Stores(bev=FakeBev(world), pano=FakePano(world), objects=objects)
        cfg = load_config("nav_demo", [*TINY_NAVIGATOR, "optim.lr=0.1", "optim.warmup_steps=0"])
        episodes = load_episodes(world, dataset, "train")
        tok = make_tokenizer(cfg, episodes)
        torch.manual_seed(0)
        model = build_navigator(cfg, tok.vocab_size, store_dims(stores))
        agent = Agent(model, cfg, NavEnv(world, max_actions=16), tok, stores, "cpu", False, 15)
        objective = NavObjective(model, agent, cfg, dataset == "reverie")
        optimizer = torch.optim.SGD(model.parameters(), lr=cfg.optim.lr)
        losses = []
        for step in range(STEPS):
            loss, values = objective(episodes[step * BATCH : (step + 1) * BATCH], None)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(values)
        agent.trace = {}
        model.eval()
        with torch.no_grad():
            entries = agent.rollout(load_episodes(world, dataset, "val_unseen")[:BATCH], "argmax")["entries"]
        logits = [[step["logits"].tolist() for step in agent.trace[b]] for b in sorted(agent.trace)]
    return {"losses": losses, "logits": logits, "trajectories": [[p[0] for p in e["trajectory"]] for e in entries]}


def compare(found: dict, pinned: dict, rtol: float = 1e-5) -> None:
    assert found["trajectories"] == pinned["trajectories"]
    assert [sorted(v) for v in found["losses"]] == [sorted(v) for v in pinned["losses"]]
    for f, p in zip(found["losses"], pinned["losses"]):
        for k in p:
            np.testing.assert_allclose(f[k], p[k], rtol=rtol, atol=1e-7, err_msg=k)
    assert [len(x) for x in found["logits"]] == [len(x) for x in pinned["logits"]]
    for f, p in zip(found["logits"], pinned["logits"]):
        for a, b in zip(f, p):
            a, b = np.asarray(a), np.asarray(b)
            valid = b > -1e3  # masked entries are -1e4
            np.testing.assert_array_equal(a > -1e3, valid)
            # log-probabilities: a policy's logits are defined up to a constant per row, and Adam turns the float
            # noise in the (zero) gradient of that constant into steps of the learning rate's size
            np.testing.assert_allclose(log_softmax(a[valid]), log_softmax(b[valid]), rtol=rtol, atol=1e-5)


def log_softmax(x: np.ndarray) -> np.ndarray:
    return x - x.max() - np.log(np.exp(x - x.max()).sum())


if __name__ == "__main__":
    PIN.write_text(json.dumps({d: pinned_run(d) for d in ("r2r", "reverie")}, indent=1) + "\n")
    print(f"wrote {PIN}")
