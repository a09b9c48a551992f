"""``bsg pretrain``: the task targets by hand, each loss learns, the run resumes exactly, train-nav --init loads it."""

from __future__ import annotations

import json
import os

import networkx as nx
import numpy as np
import pytest
import torch
from nav_fixtures import TINY_NAVIGATOR, FakeBev, FakePano
from pretrain_fixtures import FakeObjects

from bsg.nav.data import load_episodes
from bsg.nav.graph import ScanGraph
from bsg.nav.tokenizer import SPECIAL_TOKENS
from bsg.nav.world import NavWorld
from bsg.navigator import config as nav_config
from bsg.navigator.agent import Stores
from bsg.navigator.engine import make_tokenizer, train
from bsg.navigator.pretrain import build_objective, pretrain, resolve_tasks, walk_reference, weigh
from bsg.navigator.pretrain_config import load_config
from bsg.navigator.pretrain_targets import IGNORE, mask_words, progress_target, sample_steps, view_labels
from bsg.runtime.checkpoint import load_checkpoint
from m3d2.errors import InputError

SMALL = [*TINY_NAVIGATOR, "train.log_every=1", "train.threads=1"]
QUIET = {"progress": False, "echo": lambda s: None}


@pytest.fixture(scope="module")
def pre(tiny_world):
    world = NavWorld(tiny_world)
    return world, Stores(bev=FakeBev(world), pano=FakePano(world), objects=FakeObjects(world))


def _objective(world, stores, dataset, extra=()):
    cfg = load_config(None, SMALL + list(extra))
    episodes = load_episodes(world, dataset, "train")
    torch.manual_seed(0)
    obj = build_objective(cfg, world, dataset, stores, make_tokenizer(cfg.navigator(), episodes), "cpu")
    return obj, episodes


# -- targets, by hand ---------------------------------------------------------------------------------------------
def test_mlm_masks_only_word_tokens_at_the_stated_rate():
    pad, unk, cls, sep, msk = range(5)  # the special ids; words are 5..99
    rng = np.random.default_rng(0)
    B, L = 600, 48
    lengths = rng.integers(8, L + 1, B)
    mask = np.arange(L)[None] < lengths[:, None]
    ids = np.where(mask, rng.integers(5, 100, (B, L)), pad)
    ids[(rng.random((B, L)) < 0.02) & mask] = unk
    ids[:, 0] = cls
    ids[np.arange(B), lengths - 1] = sep
    words = mask & (ids >= 5)
    out, labels = mask_words(
        ids, mask, (pad, unk, cls, sep, msk), msk, np.arange(5, 100), 0.15, np.random.default_rng(1234)
    )
    sel = labels != IGNORE
    assert not (sel & ~words).any()  # never [CLS], [SEP], [PAD], [UNK]
    np.testing.assert_array_equal(labels[sel], ids[sel])
    np.testing.assert_array_equal(out[~sel], ids[~sel])  # what is not selected is unchanged
    n = words.sum()
    assert abs(sel.sum() / n - 0.15) < 4 * np.sqrt(0.15 * 0.85 / n)  # 4 sigma
    m = sel.sum()
    replaced = out[sel]
    assert abs((replaced == msk).mean() - 0.8) < 4 * np.sqrt(0.8 * 0.2 / m)
    assert ((replaced == msk) | (replaced >= 5)).all()  # a random replacement is a word
    kept = 0.1 + 0.1 / 95  # 10 % kept, and a random word equals the original once in 95
    assert abs((replaced == ids[sel]).mean() - kept) < 4 * np.sqrt(kept * (1 - kept) / m)


def test_mlm_of_the_objective_uses_the_tokenizer_special_ids(pre):
    world, stores = pre
    obj, episodes = _objective(world, stores, "r2r")
    vocab = obj.tok.vocab()
    assert [vocab[i] for i in obj.special_ids] == list(SPECIAL_TOKENS)
    ids, mask = obj.tok.encode([ep.instruction for ep in episodes], 80)
    _, labels = mask_words(ids, mask, obj.special_ids, obj.mask_id, obj.word_ids, 0.15, np.random.default_rng(0))
    sel = labels != IGNORE
    assert sel.any() and not np.isin(ids[sel], obj.special_ids).any()


def test_progress_target_is_the_normalised_distance_on_a_hand_made_graph():
    # a -3- b -4- c, a -1- d -10- c, c -2- e: d(a, c) = 7
    g = nx.Graph()
    for name, x in zip("abcde", range(5)):
        g.add_node(name, position=(float(x), 0.0, 0.0))
    for u, v, w in [("a", "b", 3.0), ("b", "c", 4.0), ("a", "d", 1.0), ("d", "c", 10.0), ("c", "e", 2.0)]:
        g.add_edge(u, v, weight=w)
    graph = ScanGraph.from_networkx("hand", g)
    i = graph.index

    def y(here, start="a", goal="c"):
        return progress_target(graph.dist, i[here], i[start], i[goal])

    assert y("a") == 1.0 and y("c") == 0.0
    assert y("b") == pytest.approx(4 / 7)
    assert y("e") == pytest.approx(2 / 7)
    assert y("d") == 1.0  # d(d, c) = 8 > 7: clipped
    assert y("b", start="c") == 0.0  # the start is the goal


def test_progress_targets_of_a_walk_are_the_remaining_path_length(pre):
    """On an R2R reference path (a shortest path) the target at step t is the path's remaining length over its
    length; the action target is the next reference viewpoint, stop at the goal."""
    world, stores = pre
    obj, episodes = _objective(world, stores, "r2r")
    batch = episodes[:6]
    steps = sample_steps([len(ep.path) for ep in batch], np.random.default_rng(3))
    seen = 0
    with torch.no_grad():
        for g in walk_reference(obj.agent, batch, steps):
            targets, progress = obj.sap_targets(g, batch)
            for b, tmap, target, y in zip(g.rows, g.maps, targets, progress):
                ep, t = batch[b], g.t
                graph = world.graph(ep.scan)
                ref = graph.indices(ep.path)
                total = graph.path_length(ref)
                assert y == pytest.approx(graph.path_length(ref[t:]) / total)
                assert target == (0 if t == len(ep.path) - 1 else tmap.index[ep.path[t + 1]] + 1)
                seen += 1
    assert seen == len(batch)


def test_view_labels_are_the_class_histograms_of_the_nearest_view():
    views = np.array([[0.0, 0.0], [np.pi / 2, 0.0], [np.pi, 0.0], [-np.pi / 2, 0.0]])
    objects = np.array([[0.1, 0.2], [-0.2, -0.1], [np.pi - 0.1, 0.0], [0.05, 0.0]])
    dist, labelled = view_labels(views, objects, np.array([2, 5, 2, 2]))
    np.testing.assert_array_equal(labelled, [True, False, True, False])
    expected = np.zeros((4, 17))
    expected[0, 2], expected[0, 5], expected[2, 2] = 2 / 3, 1 / 3, 1.0
    np.testing.assert_allclose(dist, expected, atol=1e-6)
    empty, none = view_labels(views, np.zeros((0, 2)), np.zeros(0))
    assert not none.any() and not empty.any()
    # class -1 (none of the 17: a BBoxes.json candidate) labels nothing, and does not wrap around to class 16
    other = np.array([[np.pi / 2, 0.0]])
    dist, labelled = view_labels(views, np.concatenate([objects, other]), np.array([2, 5, 2, 2, -1]))
    np.testing.assert_array_equal(labelled, [True, False, True, False])
    np.testing.assert_allclose(dist, expected, atol=1e-6)


def test_tasks_follow_the_dataset_and_the_stores(pre):
    cfg = load_config(None)
    assert resolve_tasks(cfg, "reverie", True, True) == ["mlm", "mrc", "sap", "og"]
    said = []
    assert resolve_tasks(cfg, "r2r", False, True, said.append) == ["mlm", "sap"]
    assert "MRC" in said[0]
    with pytest.raises(InputError, match="mrc needs an object store"):
        resolve_tasks(load_config(None, ["pretrain.tasks=[mlm,mrc]"]), "r2r", False, True)
    with pytest.raises(InputError, match="pretrain.ratios"):
        load_config(None, ["pretrain.tasks=[mlm,sap]", "pretrain.ratios=[1.0]"])


# -- each loss learns -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dataset,task", [("r2r", "mlm"), ("r2r", "mrc"), ("r2r", "sap"), ("reverie", "og")])
def test_each_loss_is_finite_and_decreases_when_overfitting_a_tiny_batch(pre, dataset, task):
    world, stores = pre
    obj, episodes = _objective(world, stores, dataset)
    batch = episodes[:4]
    opt = torch.optim.Adam(obj.parameters(), lr=3e-3)
    losses = []
    for _ in range(25):
        terms, stats = obj.terms(task, batch, np.random.default_rng(0))  # the same draws: the same samples
        loss = weigh(task, terms, obj.cfg)
        assert all(torch.isfinite(v) for v in terms.values())
        if task == "sap":
            assert set(terms) == {"sap_pano", "sap_bsg", "pm"}
        assert stats["total"] > 0
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], losses


# -- the run ----------------------------------------------------------------------------------------------------------
RUN = SMALL + [
    "train.max_steps=6",
    "train.batch_size=3",
    "train.eval_every=3",
    "train.ckpt_every=2",
    "data.val_episodes=3",
    "optim.lr=1e-3",
]


@pytest.fixture(scope="module")
def pretrained(pre, tiny_world, tmp_path_factory):
    world, stores = pre
    root = tmp_path_factory.mktemp("pretrain")
    said = []
    pretrain(load_config(None, RUN), tiny_world, "r2r", stores, root / "a", progress=False, echo=said.append)
    return root, said


def test_pretrain_logs_every_task_and_resumes_exactly(pre, tiny_world, pretrained):
    world, stores = pre
    root, said = pretrained
    log = [json.loads(x) for x in (root / "a" / "log.jsonl").read_text().splitlines()]
    train_lines = [r for r in log if "loss" in r]
    assert len(train_lines) == 6
    for r in train_lines:  # log_every 1: one task per line, its own loss and accuracy
        tasks = [k[len("batches_") :] for k in r if k.startswith("batches_")]
        assert len(tasks) == 1 and r[f"loss_{tasks[0]}"] == pytest.approx(r["loss"])
    assert {k for r in train_lines for k in r if k.startswith("batches_")} <= {
        f"batches_{t}" for t in ("mlm", "mrc", "sap")
    }
    val = [r for r in log if "val/acc_sap" in r]
    assert len(val) == 2 and {"val/acc_mlm", "val/acc_mrc", "val/loss_sap"} <= set(val[0])
    assert any("MLM:" in s or "MRC:" in s or "SAP-PM:" in s for s in said)
    ckpt = load_checkpoint(root / "a" / "last.pt")
    assert ckpt["kind"] == "pretrain" and ckpt["step"] == 6
    assert any(k.startswith("nav.") for k in ckpt["model"]) and any(k.startswith("heads.") for k in ckpt["model"])
    with pytest.raises(InputError, match="expected a navigator"):
        load_checkpoint(root / "a" / "last.pt", kind="nav")  # bsg navigate refuses it

    cfg = load_config(None, RUN)
    pretrain(cfg, tiny_world, "r2r", stores, root / "b", stop_after=3, **QUIET)
    pretrain(cfg, tiny_world, "r2r", stores, root / "b", resume=True, **QUIET)
    b = [json.loads(x) for x in (root / "b" / "log.jsonl").read_text().splitlines()]
    strip = [{k: v for k, v in r.items() if k not in ("wall_s", "grad_norm")} for r in log]
    assert strip == [{k: v for k, v in r.items() if k not in ("wall_s", "grad_norm")} for r in b]


def test_train_nav_init_loads_the_pretrained_navigator(pre, tiny_world, pretrained, tmp_path):
    world, stores = pre
    root, _ = pretrained
    ckpt = load_checkpoint(root / "a" / "last.pt")
    cfg = nav_config.load_config(
        None, SMALL + ["train.max_steps=1", "train.batch_size=2", "data.val_episodes=2", "train.eval_every=1000"]
    )
    said = []
    summary = train(
        cfg,
        tiny_world,
        "r2r",
        Stores(bev=stores.bev, pano=stores.pano),
        tmp_path / "ft",
        init=str(root / "a" / "last.pt"),
        progress=False,
        echo=said.append,
        store_paths={"pano": str(tmp_path / "stores" / "pano")},
    )
    assert summary["step"] == 1
    run = json.loads((tmp_path / "ft" / "run.json").read_text())  # inputs relative to the run: no absolute path
    assert run["stores"] == {"pano": "../stores/pano"} and not os.path.isabs(run["init"])
    assert (tmp_path / "ft" / run["init"]).resolve() == (root / "a" / "last.pt").resolve()
    line = next(s for s in said if s.startswith("init from"))
    n = sum(1 for k in ckpt["model"] if k.startswith("nav."))
    assert f"loaded {n} of {n} navigator tensors" in line and "dropped" in line and "mlm" in line
    ft = load_checkpoint(tmp_path / "ft" / "last.pt", kind="nav")
    assert ft["vocab"] == ckpt["vocab"]  # the pretraining's vocabulary
    # one step of lr 1e-5 moves the weights by about 1e-5: they start from the pretrained ones
    torch.testing.assert_close(ft["model"]["text.pos.weight"], ckpt["model"]["nav.text.pos.weight"], atol=1e-4, rtol=0)
    bad = nav_config.load_config(None, SMALL + ["model.hidden=64", "train.max_steps=1", "train.batch_size=2"])
    with pytest.raises(InputError, match="model.hidden 32 vs 64"):
        train(
            bad,
            tiny_world,
            "r2r",
            Stores(bev=stores.bev, pano=stores.pano),
            tmp_path / "bad",
            init=str(root / "a" / "last.pt"),
            **QUIET,
        )


def test_shipped_configs_build_the_network_nav_demo_finetunes():
    demo, paper = load_config("pretrain_demo"), load_config("pretrain_paper")
    nav = nav_config.load_config("nav_demo")
    assert demo.model == nav.model and demo.policy == nav.policy  # train-nav --config nav_demo --init works
    assert (paper.train.batch_size, paper.train.max_steps, paper.optim.lr) == (32, 100_000, 1e-4)
    assert paper.pretrain.mask_prob == 0.15 and paper.pretrain.sap_balance == 0.5 and not paper.pretrain.ratios


def test_sap_weighs_the_two_branches_by_half():
    cfg = load_config(None)
    t = {"sap_pano": torch.tensor(1.0), "sap_bsg": torch.tensor(2.0), "pm": torch.tensor(0.5)}
    assert float(weigh("sap", t, cfg)) == pytest.approx(0.5 * 1.0 + 0.5 * (2.0 + 0.5))  # L_SAP, L_SAP-PM
    assert float(weigh("sap", {"sap_bsg": t["sap_bsg"], "pm": t["pm"]}, cfg)) == pytest.approx(2.5)  # BSG only
    assert float(weigh("mlm", {"mlm": torch.tensor(3.0)}, cfg)) == 3.0


def test_pretrain_command_is_registered():
    from bsg.cli import main

    with pytest.raises(SystemExit) as e:
        main(["pretrain", "--help"])
    assert e.value.code == 0
