"""The BSG navigator: BEV Scene Graph operations by hand, masks, batching, learning, resume, navigate -> eval-nav."""

from __future__ import annotations

import json
import os

import ddp_spawn
import numpy as np
import pytest
import torch
from nav_fixtures import TINY_NAVIGATOR, FakeBev, FakePano, cell_grid
from nav_reference import ReferenceAgent

from bsg.nav.data import Episode, load_episodes, shuffle_instructions
from bsg.nav.env import NavEnv
from bsg.nav.evaluate import evaluate_file
from bsg.nav.submission import write_submission
from bsg.nav.world import NavWorld
from bsg.navigator import navigate as navigate_module
from bsg.navigator.agent import Agent, Stores, demonstrator_target, nearest_direction
from bsg.navigator.bsg_ops import backtrack, node_embeddings, overlap_masks, pooling_weights
from bsg.navigator.config import load_config
from bsg.navigator.engine import build_navigator, make_tokenizer, run_policy, score, store_dims, train
from bsg.navigator.model import NEG
from bsg.navigator.navigate import navigate
from bsg.navigator.topomap import TopoMap
from bsg.runtime.checkpoint import load_checkpoint
from m3d2.errors import InputError

SMALL = [*TINY_NAVIGATOR, "optim.lr=1e-3", "train.log_every=1"]
QUIET = {"progress": False, "echo": lambda s: None}


@pytest.fixture(scope="module")
def nav(tiny_world):
    world = NavWorld(tiny_world)
    return world, Stores(bev=FakeBev(world), pano=FakePano(world))


# -- the BSG operations, by hand ----------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [4, 9, 16])
def test_node_embedding_is_the_mean_of_the_nearest_cells(n):
    cells = cell_grid()  # 11 x 11 over [-5, 5] m: cell size 10/11 m
    bev = torch.as_tensor(cells, dtype=torch.float64)  # features = the cell coordinates
    size = 10 / 11
    # a point at a cell centre: its n nearest cells are centred on it for n = 9 (3 x 3); for 4 and 16 the
    # neighbourhood is offset by half a cell, so use a point at a cell corner where 4 and 16 are symmetric
    point = np.array([[0.0, 0.0]]) if n == 9 else np.array([[size / 2, size / 2]])
    emb = node_embeddings(bev, cells, point, n).numpy()
    centre = point[0] if n == 9 else np.array([size / 2, size / 2])
    np.testing.assert_allclose(emb[0], centre, atol=1e-6)
    # and the hand-picked cells: 3 x 3 around the centre for n = 9
    if n == 9:
        picked = cells[(np.abs(cells[:, 0]) < 1.0) & (np.abs(cells[:, 1]) < 1.0)]
        assert len(picked) == 9
        np.testing.assert_allclose(emb[0], picked.mean(0), atol=1e-6)


def test_gaussian_weights_normalised_peaked_and_uniform_switch():
    cells = cell_grid()
    offsets = np.array([[1.3, -0.4], [-2.0, 2.2]])
    idx, w = pooling_weights(cells, offsets, 9, "gaussian", 2.0, "m")
    np.testing.assert_allclose(w.sum(1), 1.0)
    nearest = np.argmin(np.linalg.norm(cells[None] - offsets[:, None], axis=-1), axis=1)
    assert (idx[np.arange(2), w.argmax(1)] == nearest).all()
    d2 = ((cells[idx] - offsets[:, None]) ** 2).sum(-1)
    expected = np.exp(-d2 / 4.0)
    np.testing.assert_allclose(w, expected / expected.sum(1, keepdims=True))
    _, wc = pooling_weights(cells, offsets, 9, "gaussian", 2.0, "cell")
    assert wc.max() > w.max()  # in cell units the same variance is narrower (cells are 0.91 m)
    _, wu = pooling_weights(cells, offsets, 9, "uniform")
    np.testing.assert_allclose(wu, 1 / 9)


def test_backtracking_merge_hand_made_map():
    # map nodes 1..5 (0 = stop); candidates of the current node: nodes 2 (visited), 3, 4 (visited); node 5 is
    # a frontier node elsewhere in the map, node 1 the visited start
    local = torch.tensor([[0.5, 1.0, 2.0, 4.0, 9.0]])  # stop, cand 2, cand 3, cand 4, padding
    cand_node = torch.tensor([[2, 3, 4, 0]])
    cand_mask = torch.tensor([[True, True, True, False]])
    cand_visited = torch.tensor([[True, False, True, False]])
    out = backtrack(local, cand_node, cand_mask, cand_visited, num_nodes=5)
    back = 1.0 + 4.0  # the visited candidates' scores
    np.testing.assert_allclose(out.numpy(), [[0.5, back, back, 2.0, back, back]])


def test_overlap_masks_are_the_shifted_grid():
    cells = cell_grid()
    new_in_old, old_in_new = overlap_masks(cells, np.array([2.0, 0.0]))
    # moving 2 m towards +x: new cells with x + 2 < 5 lie in the old grid, old cells with x - 2 >= -5 in the new
    np.testing.assert_array_equal(new_in_old, cells[:, 0] + 2.0 < 5.0)
    np.testing.assert_array_equal(old_in_new, cells[:, 0] - 2.0 >= -5.0)
    a, b = overlap_masks(cells, np.array([20.0, 0.0]))
    assert not a.any() and not b.any()


def test_overlap_masks_of_a_batch_of_shifts_are_those_of_each_shift():
    cells = cell_grid().astype(np.float64)
    shifts = np.array([[2.0, 0.0], [-1.3, 0.7], [20.0, 0.0], [0.0, 0.0]])
    new_in_old, old_in_new = overlap_masks(cells, shifts)
    assert new_in_old.shape == old_in_new.shape == (4, len(cells))
    for i, shift in enumerate(shifts):
        a, b = overlap_masks(cells, shift)
        np.testing.assert_array_equal(new_in_old[i], a)
        np.testing.assert_array_equal(old_in_new[i], b)


def test_temporal_update_attends_only_to_overlapping_cells(nav):
    world, stores = nav
    cfg = load_config(None, SMALL)
    model = build_navigator(cfg, 50, {"bev": 8, "pano": 8, "cells": 121}).eval()
    cells = cell_grid()
    new_in_old, old_in_new = overlap_masks(cells, np.array([3.0, -1.0]))
    allowed = torch.as_tensor(new_in_old[:, None] & old_in_new[None, :])[None]
    g = torch.Generator().manual_seed(0)
    bev, prev = torch.randn(1, 121, 8, generator=g), torch.randn(1, 121, 32, generator=g)
    with torch.no_grad():
        plain = model.encode_bev(bev)
        upd = model.encode_bev(bev, prev, allowed)
        prev2 = prev.clone()
        prev2[0, ~torch.as_tensor(old_in_new)] += 100.0  # old cells outside the overlap change
        upd2 = model.encode_bev(bev, prev2, allowed)
    outside = ~torch.as_tensor(new_in_old)
    torch.testing.assert_close(upd[0, outside], plain[0, outside])  # no key: unchanged
    assert not torch.allclose(upd[0, ~outside], plain[0, ~outside])  # inside: updated
    torch.testing.assert_close(upd2, upd)  # keys outside the overlap are never attended


def test_nearest_direction_and_demonstrator(nav):
    angles = np.array([[0.0, 0.0], [np.pi / 2, 0.0], [np.pi, 0.0], [-np.pi / 2, 0.3]])
    got = nearest_direction(angles, np.array([0.1, 3.1, -1.4]), np.array([0.0, 0.0, 0.2]))
    np.testing.assert_array_equal(got, [0, 2, 3])
    world, _ = nav
    ep = load_episodes(world, "r2r", "train")[0]
    graph = world.graph(ep.scan)
    tmap = TopoMap()
    start = graph.index[ep.start]
    nb = graph.neighbours(start)
    tmap.visit(ep.start, graph.positions[start], 1, [graph.ids[j] for j in nb], graph.positions[nb])
    target = demonstrator_target(ep, graph, tmap, 0, r4r=False)
    assert tmap.ids[target - 1] == ep.path[1]  # R2R paths are shortest paths: the next reference viewpoint


# -- the model on batches -----------------------------------------------------------------------------------------
def _agent(world, stores, cfg, episodes):
    tok = make_tokenizer(cfg, episodes)
    torch.manual_seed(0)
    model = build_navigator(cfg, tok.vocab_size, store_dims(stores)).eval()
    return Agent(model, cfg, NavEnv(world, max_actions=16), tok, stores, torch.device("cpu"), False, 15)


@pytest.mark.parametrize("branch,progress", [("full", False), ("bsg", False), ("pano", True)])
def test_batched_rollout_equals_single_episodes(nav, branch, progress):
    world, stores = nav
    cfg = load_config(None, SMALL + [f"policy.branch={branch}", f"policy.progress_feature={str(progress).lower()}"])
    episodes = load_episodes(world, "r2r", "val_unseen")[:4]
    agent = _agent(world, stores, cfg, load_episodes(world, "r2r", "train"))
    with torch.no_grad():
        batched = agent.rollout(episodes, "argmax")["entries"]
        single = [agent.rollout([ep], "argmax")["entries"][0] for ep in episodes]
    assert batched == single
    with torch.no_grad():
        tf = agent.rollout(episodes, "teacher")
        one = sum(float(agent.rollout([ep], "teacher")["loss"]) for ep in episodes) / len(episodes)
    assert float(tf["loss"]) == pytest.approx(one, rel=1e-4)


def _recorded_rollout(agent, episodes, mode):
    """(every step's inputs, the rollout, the gradients of its loss) of a rollout whose policy never stops: long
    walks with revisits, backtracking and nodes observed several times."""
    steps, real = [], agent.model.step

    def step(text, s):
        steps.append({k: v.detach().clone() for k, v in s.items()})
        out = dict(real(text, s))
        out["logits"] = out["logits"].clone()
        out["logits"][:, 0] = NEG
        return out

    agent.model.step = step
    agent.model.zero_grad()
    torch.manual_seed(1)
    try:
        with torch.set_grad_enabled(mode != "argmax"):
            out = agent.rollout(episodes, mode)
    finally:
        del agent.model.step
    grads = {}
    if mode != "argmax":
        (out["loss"] + out["branch_loss"]).backward()
        grads = {n: p.grad.clone() for n, p in agent.model.named_parameters() if p.grad is not None}
    return steps, out, grads


@pytest.mark.parametrize(
    "extra",
    [
        [],
        ["policy.branch=bsg", "policy.pooling=uniform", "policy.node_cells=4"],
        ["policy.branch=pano"],
        ["policy.gaussian_unit=cell", "policy.node_cells=16", "model.hidden=24"],  # D not a multiple of 32
    ],
)
def test_batched_inputs_equal_the_per_episode_reference(nav, extra):
    """The batched input assembly (caches, grouped node-feature means, one shortest-path call) gives the model the
    same tensors, bit for bit, as the per-episode loops it replaced (tests/nav_reference.py), hence the same
    actions and losses; gradients agree to float32 rounding (the backward sums in another order: the text's keys and
    values, projected once per rollout, gather every step's gradients before their projection's)."""
    world, stores = nav
    cfg = load_config(None, SMALL + extra)
    agent = _agent(world, stores, cfg, load_episodes(world, "r2r", "train"))
    ref = ReferenceAgent(
        agent.model, cfg, NavEnv(world, max_actions=16), agent.tok, stores, torch.device("cpu"), False, 15
    )
    episodes = load_episodes(world, "r2r", "val_unseen")[:4]
    for mode in ("teacher", "sample", "argmax"):  # the first mode fills the agent's caches, the others read them
        new, out, grads = _recorded_rollout(agent, episodes, mode)
        old, out_ref, grads_ref = _recorded_rollout(ref, episodes, mode)
        assert len(new) == len(old) > 1
        for t, (a, b) in enumerate(zip(new, old)):
            assert a.keys() == b.keys()
            for key in a:
                assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), (mode, t, key)
        assert out["entries"] == out_ref["entries"]
        assert out["steps"] == out_ref["steps"]
        assert torch.equal(out["loss"], out_ref["loss"]) and torch.equal(out["branch_loss"], out_ref["branch_loss"])
        assert grads.keys() == grads_ref.keys()
        for name in grads:
            torch.testing.assert_close(grads[name], grads_ref[name], rtol=1e-5, atol=1e-6)


def test_stop_at_current_puts_the_stop_token_at_the_current_node_in_the_distance_bias(nav):
    """policy.stop_at_current: the stop row and column of the graph-distance matrix are the current node's graph
    distances (the path-distance position feature of every node); off (DUET, the default), they are 0."""
    world, stores = nav
    episodes = load_episodes(world, "r2r", "val_unseen")[:4]
    records = {}
    for on in (False, True):
        cfg = load_config(None, SMALL + [f"policy.stop_at_current={str(on).lower()}"])
        agent = _agent(world, stores, cfg, load_episodes(world, "r2r", "train"))
        records[on], _, _ = _recorded_rollout(agent, episodes, "argmax")
        assert len(records[on]) > 2
    for s in records[False]:
        assert not s["pair_dist"][:, 0].any() and not s["pair_dist"][:, :, 0].any()
    moved = False
    for s in records[True]:
        row, here_dist = s["pair_dist"][:, 0, 1:], s["node_pos"][..., 5]
        assert torch.equal(row, here_dist) and torch.equal(s["pair_dist"][:, 1:, 0], here_dist)
        assert torch.equal(s["pair_dist"][:, 0, 0], torch.zeros(len(row)))
        moved |= bool((row > 0).any())
    assert moved  # walks leave the start: the row is not all zero


def test_learned_fusion_starts_as_the_fixed_fusion_and_trains_its_gates(nav):
    """policy.fusion=learned: with the same seed the model has the fixed fusion's parameters plus two gates whose
    sigmoid is the constants at initialisation, so the untrained model walks and scores as the fixed one does; the
    gates get gradients (they learn), a constant of 0 or 1 is refused, and the run key of the fixed fusion is the
    one it had before the switch existed."""
    from bsg.experiments.identity import key_inputs, nav_key

    world, stores = nav
    episodes = load_episodes(world, "r2r", "val_unseen")[:4]
    train_eps = load_episodes(world, "r2r", "train")
    agents = {
        f: _agent(world, stores, load_config(None, SMALL + [f"policy.fusion={f}"]), train_eps)
        for f in ("fixed", "learned")
    }
    fixed, learned = (dict(agents[f].model.named_parameters()) for f in ("fixed", "learned"))
    assert set(learned) - set(fixed) == {"fuse_grid.weight", "fuse_grid.bias", "fuse_branch.weight", "fuse_branch.bias"}
    assert all(torch.equal(fixed[n], learned[n]) for n in fixed)
    assert torch.sigmoid(learned["fuse_grid.bias"]).item() == pytest.approx(0.5)
    assert torch.sigmoid(learned["fuse_branch.bias"]).item() == pytest.approx(0.7)
    with torch.no_grad():
        walks = {f: a.rollout(episodes, "argmax")["entries"] for f, a in agents.items()}
    assert walks["fixed"] == walks["learned"]
    _, out, grads = _recorded_rollout(agents["learned"], episodes, "teacher")
    _, out_fixed, _ = _recorded_rollout(agents["fixed"], episodes, "teacher")
    assert out["loss"].item() == pytest.approx(out_fixed["loss"].item(), rel=1e-5)
    for gate in ("fuse_grid.weight", "fuse_branch.weight"):
        assert grads[gate].abs().sum() > 0, gate
    with pytest.raises(InputError, match="policy.bsg_weight"):
        load_config(None, ["policy.fusion=learned", "policy.bsg_weight=1.0"])
    cfg = {f: load_config(None, SMALL + [f"policy.fusion={f}"]) for f in ("fixed", "learned")}
    assert "fusion" not in key_inputs(cfg["fixed"], "r2r", "w", {})["config"]["policy"]
    assert key_inputs(cfg["learned"], "r2r", "w", {})["config"]["policy"]["fusion"] == "learned"
    assert nav_key(cfg["fixed"], "r2r", "w", {}) != nav_key(cfg["learned"], "r2r", "w", {})
    # navigate cannot re-weight a learned fusion (the constants are only its starting point)
    with pytest.raises(InputError, match="learned its fusion weights"):
        navigate_module.decision_overrides(cfg["learned"], ["policy.bsg_weight=1.0"])
    assert navigate_module.decision_overrides(cfg["fixed"], ["policy.bsg_weight=1.0"]).policy.bsg_weight == 1.0


def test_object_classes_switch_feeds_the_store_class_ids_to_the_object_tokens(nav):
    """model.object_classes: each object token gets its store class id's embedding, so objects that differ only in
    class get different grounding scores; without the switch, identical features and angles mean identical scores.
    The store's -1 (none of the 17 classes, --candidates bboxes) is the embedding's extra last row, index 17."""
    from pretrain_fixtures import FakeObjects

    world, stores = nav
    objects = FakeObjects(world)
    for key, (ids, angles, classes) in objects._meta.items():  # every object of a viewpoint looks alike
        objects._f[key] = np.zeros_like(objects._f[key])
        other = np.arange(len(classes)) % 3 == 0  # every third object: not one of the 17 classes
        objects._meta[key] = (ids, np.zeros_like(angles), np.where(other, -1, classes))
    stores = Stores(bev=stores.bev, pano=stores.pano, objects=objects)
    episode = load_episodes(world, "reverie", "val_unseen")[0]
    classes = objects.objects(episode.scan, episode.path[0])[2]
    assert len(set(classes.tolist())) > 2 and -1 in classes.tolist()
    for on in (False, True):
        cfg = load_config(None, SMALL + [f"model.object_classes={str(on).lower()}"])
        agent = _agent(world, stores, cfg, load_episodes(world, "reverie", "train"))
        assert hasattr(agent.model, "obj_class") == on
        if on:
            assert agent.model.obj_class.num_embeddings == 17 + 1
        seen, real = [], agent.model.step

        def step(text, s, seen=seen, real=real):
            seen.append((s, real(text, s)))
            return seen[-1][1]

        agent.model.step = step
        with torch.no_grad():
            agent.rollout([episode], "argmax")
        s, out = seen[0]
        m = len(classes)
        assert int(s["obj_mask"][0].sum()) == m
        scores = out["objects"][0, :m]
        if on:
            assert s["obj_classes"][0, :m].tolist() == np.where(classes < 0, 17, classes).tolist()
            same = torch.as_tensor(classes[:, None] == classes[None])
            differ = (scores[:, None] - scores[None]).abs() > 1e-6
            assert torch.equal(differ, ~same)  # equal scores exactly where the classes are equal
        else:
            assert "obj_classes" not in s
            torch.testing.assert_close(scores, scores[:1].expand(m))


def test_trajectories_are_edge_walks_and_pass_eval_nav(nav, tiny_world, tmp_path):
    world, stores = nav
    cfg = load_config(None, SMALL)
    episodes = load_episodes(world, "r2r", "val_unseen")
    agent = _agent(world, stores, cfg, load_episodes(world, "r2r", "train"))
    entries = run_policy(agent, episodes)
    for ep, entry in zip(episodes, entries):
        graph = world.graph(ep.scan)
        path = [graph.index[vp] for vp, _, _ in entry["trajectory"]]
        assert path[0] == graph.index[ep.start]
        assert all(graph.has_edge(a, b) for a, b in zip(path[:-1], path[1:]))  # no jump, by construction
    write_submission(tmp_path / "sub.json", entries)
    summary, rows = evaluate_file(tiny_world, "r2r", "val_unseen", tmp_path / "sub.json")
    assert len(rows) == len(episodes) and 0.0 <= summary["sr"] <= 1.0


# -- training -----------------------------------------------------------------------------------------------------
def test_policy_overfits_a_few_training_episodes(nav, tiny_world, tmp_path):
    world, stores = nav
    cfg = load_config(
        None,
        SMALL
        + [
            "train.max_steps=60",
            "train.batch_size=4",
            "train.eval_every=1000",
            "train.ckpt_every=1000",
            "data.train_split=val_unseen",
            "data.val_episodes=4",
            "data.val_split=val_unseen",
            "loss.tf_weight=1.0",
            "optim.lr=2e-3",
            "train.threads=1",
        ],
    )
    # train on the first 4 instructions only (the sampler sees 4 episodes: every batch is the same 4)
    from bsg.navigator import engine

    real = engine.training_episodes
    engine.training_episodes = lambda w, d, c: real(w, d, c)[:4]
    try:
        summary = train(cfg, tiny_world, "r2r", stores, tmp_path / "run", **QUIET)
    finally:
        engine.training_episodes = real
    assert summary["finished"]
    log = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    losses = [r["loss_tf"] for r in log if "loss" in r]
    assert np.mean(losses[-5:]) < 0.1 * np.mean(losses[:5])
    val = [r for r in log if "val/sr" in r][-1]
    assert val["val/sr"] == 1.0  # the 4 training instructions are the 4 validated ones


def test_the_words_decide_three_instructions_from_one_start_reach_three_neighbours(nav):
    """The language pathway: three episodes with the same start and heading that differ only in their instruction
    (and goal, a neighbour each) are told apart within 50 teacher-forcing steps, from position embeddings at BERT's
    scale (``model.pos_init_std=0.02``; at PyTorch's N(0, 1) the positions drown the words and the loss is still
    near ln 3 there)."""
    world, stores = nav
    scan = world.scans()[0]
    g = world.graph(scan)
    start = next(v for v in g.ids if sum(g.has_edge(g.index[v], g.index[u]) for u in g.ids) >= 3)
    goals = [u for u in g.ids if g.has_edge(g.index[start], g.index[u])][:3]
    texts = ["walk to the red door and wait", "walk to the blue sofa and wait", "walk to the green plant and wait"]
    episodes = [Episode(instr_id=f"{k}_0", scan=scan, path=(start, goal), heading=0.3, instruction=text, path_id=k,
                        has_goal=True) for k, (goal, text) in enumerate(zip(goals, texts))]  # fmt: skip
    cfg = load_config(None, SMALL + ["model.pos_init_std=0.02", "train.threads=1"])
    agent = _agent(world, stores, cfg, episodes)
    optimizer = torch.optim.Adam(agent.model.parameters(), lr=cfg.optim.lr)
    agent.model.train()
    for _ in range(50):
        loss = agent.rollout(episodes, "teacher")["loss"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert loss.item() < 0.3
    agent.model.eval()
    with torch.no_grad():
        entries = agent.rollout(episodes, "argmax")["entries"]
    assert [e["trajectory"][-1][0] for e in entries] == goals


def test_pos_init_std_scales_the_position_embeddings_and_draws_nothing(nav):
    world, stores = nav
    episodes = load_episodes(world, "r2r", "train")
    models = {}
    for std in (1.0, 0.02):
        cfg = load_config(None, SMALL + [f"model.pos_init_std={std}"])
        models[std] = _agent(world, stores, cfg, episodes).model.state_dict()
    for name, value in models[1.0].items():
        expected = value * 0.02 if name == "text.pos.weight" else value
        torch.testing.assert_close(models[0.02][name], expected, rtol=0, atol=0, msg=name)
    assert 0.9 < models[1.0]["text.pos.weight"].std().item() < 1.1


def test_object_grounding_overfits_a_few_reverie_episodes(nav):
    """The OG loss reaches the object heads: on 4 REVERIE instructions, teacher forcing with the OG term drives it
    down, and the greedy answer at each goal (the teacher path ends there) becomes the target object."""
    from pretrain_fixtures import FakeObjects

    world, stores = nav
    stores = Stores(bev=stores.bev, pano=stores.pano, objects=FakeObjects(world))
    episodes = load_episodes(world, "reverie", "train")[:4]
    cfg = load_config(None, SMALL + ["optim.lr=2e-3"])
    agent = _agent(world, stores, cfg, episodes)
    agent.model.train()
    optimizer = torch.optim.Adam(agent.model.parameters(), lr=cfg.optim.lr)
    curve = []
    for _ in range(40):
        out = agent.rollout(episodes, "teacher")
        optimizer.zero_grad()
        (out["loss"] + out["og_loss"]).backward()
        optimizer.step()
        curve.append(out["og_loss"].item())
    assert curve[0] > 0 and np.mean(curve[-3:]) < 0.1 * curve[0]
    agent.model.eval()
    with torch.no_grad():
        picked = agent.rollout(episodes, "teacher")["pred_objects"]
    assert picked == [ep.obj_id for ep in episodes]


def test_train_nav_warns_when_instructions_are_longer_than_the_model_reads(nav, tiny_world, tmp_path):
    world, stores = nav
    lines = []
    cfg = load_config(None, SMALL + ["train.max_steps=1", "train.eval_every=1000", "model.max_text_len=6"])
    train(cfg, tiny_world, "r2r", stores, tmp_path / "short", progress=False, echo=lines.append)
    warned = [x for x in lines if x.startswith("warning: ") and "model.max_text_len=6" in x]
    assert len(warned) == 2 and "train instructions" in warned[0] and "validation instructions" in warned[1]
    lines.clear()
    cfg = load_config(None, SMALL + ["train.max_steps=1", "train.eval_every=1000", "model.max_text_len=512"])
    train(cfg, tiny_world, "r2r", stores, tmp_path / "long", progress=False, echo=lines.append)
    assert not any(x.startswith("warning: ") for x in lines)


def test_resume_reproduces_the_loss_curve(nav, tiny_world, tmp_path):
    world, stores = nav
    cfg = load_config(
        None,
        SMALL
        + [
            "train.max_steps=6",
            "train.batch_size=2",
            "train.eval_every=3",
            "train.ckpt_every=2",
            "data.val_episodes=2",
        ],
    )
    train(cfg, tiny_world, "r2r", stores, tmp_path / "a", **QUIET)
    train(cfg, tiny_world, "r2r", stores, tmp_path / "b", stop_after=3, **QUIET)
    with pytest.raises(InputError, match="already holds a run"):
        train(cfg, tiny_world, "r2r", stores, tmp_path / "b", **QUIET)
    train(cfg, tiny_world, "r2r", stores, tmp_path / "b", resume=True, **QUIET)

    def curve(run):
        return [
            (r["step"], r["loss"]) for r in map(json.loads, (run / "log.jsonl").read_text().splitlines()) if "loss" in r
        ]

    assert curve(tmp_path / "a") == curve(tmp_path / "b")
    # the checkpoint navigates, and its submission is what eval-nav scores
    entries = navigate(str(tmp_path / "b" / "best.pt"), tiny_world, "r2r", "val_unseen", stores)
    summary = score(world, "r2r", load_episodes(world, "r2r", "val_unseen"), entries)
    assert set(summary) >= {"sr", "spl", "ndtw"}
    with pytest.raises(InputError, match="trained on r2r"):
        navigate(str(tmp_path / "b" / "best.pt"), tiny_world, "reverie", "val_unseen", stores)


def test_a_finished_run_given_more_steps_continues_as_one_longer_run(nav, tiny_world, tmp_path):
    """A constant rate after warm-up (``optim.min_lr_ratio`` 1, nav_demo's): ``--resume --set train.max_steps=6`` on
    a finished 3-step run gives the loss curve, validations and weights of one 6-step run; under a cosine schedule
    (whose rates depend on the run's length) the same resume is refused."""
    world, stores = nav
    base = SMALL + ["train.batch_size=2", "train.eval_every=3", "train.ckpt_every=2", "data.val_episodes=2"]
    six = load_config(None, base + ["train.max_steps=6"])
    assert six.optim.min_lr_ratio == 1.0 and six.optim.warmup_steps == 0
    train(six, tiny_world, "r2r", stores, tmp_path / "a", **QUIET)
    train(load_config(None, base + ["train.max_steps=3"]), tiny_world, "r2r", stores, tmp_path / "b", **QUIET)
    assert json.loads((tmp_path / "b" / "run.json").read_text())["finished"]
    train(six, tiny_world, "r2r", stores, tmp_path / "b", resume=True, **QUIET)

    def log(run):
        return [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]

    def drop_time(rows):
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]

    assert drop_time(log(tmp_path / "a")) == drop_time(log(tmp_path / "b"))  # losses, rates, validations
    a, b = (load_checkpoint(tmp_path / r / "last.pt", kind="nav") for r in "ab")
    assert a["step"] == b["step"] == 6 and all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    assert json.loads((tmp_path / "b" / "run.json").read_text())["finished"]

    cosine = base + ["optim.min_lr_ratio=0.1"]
    train(load_config(None, cosine + ["train.max_steps=3"]), tiny_world, "r2r", stores, tmp_path / "c", **QUIET)
    with pytest.raises(InputError, match=r"\(train\.max_steps\).*too when optim\.min_lr_ratio is 1"):
        train(
            load_config(None, cosine + ["train.max_steps=6"]),
            tiny_world,
            "r2r",
            stores,
            tmp_path / "c",
            resume=True,
            **QUIET,
        )


def test_navigate_changes_the_decision_rule_of_trained_weights(nav, tiny_world, tmp_path, monkeypatch):
    """--set policy.bsg_weight=1 / 0 decides by the BSG / panoramic branch of the same weights; weights stay fixed."""
    world, stores = nav
    cfg = load_config(None, SMALL + ["train.max_steps=2", "train.eval_every=2", "data.val_episodes=2"])
    train(cfg, tiny_world, "r2r", stores, tmp_path / "run", **QUIET)
    ckpt = str(tmp_path / "run" / "best.pt")
    seen = []
    real_load = navigate_module.load_navigator

    def recording_load(*args, **kwargs):
        model, *rest = real_load(*args, **kwargs)
        step = model.step

        def recorded(text, s):
            out = step(text, s)
            seen.append(out)
            return out

        model.step = recorded
        return (model, *rest)

    monkeypatch.setattr(navigate_module, "load_navigator", recording_load)
    for overrides, branch in ((["policy.bsg_weight=1.0"], "bsg"), (["policy.bsg_weight=0"], "pano")):
        seen.clear()
        navigate(ckpt, tiny_world, "r2r", "val_unseen", stores, overrides=overrides)
        assert seen and all(torch.allclose(o["logits"], o[branch]) for o in seen), overrides
    seen.clear()
    navigate(ckpt, tiny_world, "r2r", "val_unseen", stores)  # the trained 0.7 / 0.3
    assert not all(torch.allclose(o["logits"], o["bsg"]) for o in seen)
    for bad, expected in (("model.hidden=64", "model.hidden cannot change after training"),
                          ("policy.bsg_weight=2", "policy.bsg_weight")):  # fmt: skip
        with pytest.raises(InputError, match=expected):
            navigate(ckpt, tiny_world, "r2r", "val_unseen", stores, overrides=[bad])


def test_navigate_with_shuffled_instructions_reads_other_paths_texts_under_its_own_ids(nav, tiny_world, tmp_path,
                                                                                       monkeypatch):  # fmt: skip
    world, stores = nav
    cfg = load_config(None, SMALL + ["train.max_steps=1", "train.eval_every=1000", "data.val_episodes=2"])
    train(cfg, tiny_world, "r2r", stores, tmp_path / "run", **QUIET)
    read = []
    real_run = navigate_module.run_policy

    def recording(agent, episodes, *args):
        read.append(episodes)
        return real_run(agent, episodes, *args)

    monkeypatch.setattr(navigate_module, "run_policy", recording)
    ckpt = str(tmp_path / "run" / "last.pt")
    given = navigate(ckpt, tiny_world, "r2r", "val_unseen", stores)
    shuffled = navigate(ckpt, tiny_world, "r2r", "val_unseen", stores, instructions="shuffled")
    episodes = load_episodes(world, "r2r", "val_unseen")
    assert [e.instruction for e in read[0]] == [e.instruction for e in episodes]
    assert [e.instruction for e in read[1]] == [e.instruction for e in shuffle_instructions(episodes, 0)]
    assert all(a.instruction != b.instruction for a, b in zip(read[0], read[1]))
    assert [e["instr_id"] for e in shuffled] == [e["instr_id"] for e in given]
    write_submission(tmp_path / "sub.json", shuffled)
    _, rows = evaluate_file(tiny_world, "r2r", "val_unseen", tmp_path / "sub.json")  # scored against its own paths
    assert len(rows) == len(episodes)
    with pytest.raises(InputError, match="instructions='reversed'"):
        navigate(ckpt, tiny_world, "r2r", "val_unseen", stores, instructions="reversed")


# -- DDP ----------------------------------------------------------------------------------------------------------
# 4 steps of 4 episodes (2 processes x 2, or 1 x 4) out of 12 (a multiple of the process count, so the sampler adds
# no wrap-around padding: both runs see the same episodes per step, with an epoch boundary after step 3); student
# forcing still runs (and samples per process) but with weight 0, and without dropout, so both runs compute the
# same update up to float rounding
DDP = SMALL + [
    "train.max_steps=4",
    "train.eval_every=1000",
    "train.ckpt_every=1000",
    "data.val_episodes=2",
    "loss.sf_weight=0.0",
    "train.threads=1",
]


def _first_12_episodes(engine):
    real = engine.training_episodes
    engine.training_episodes = lambda w, d, c: real(w, d, c)[:12]
    return real


def _ddp_worker(rank, world, ports, root, data):
    """One torchrun-like process: 2 steps, an interruption, a resume to step 4; saves its final weights."""
    ddp_spawn.join_env(rank, world, ports[0])
    torch.set_num_threads(1)
    from bsg.navigator import engine

    models = []
    real = engine.build_navigator
    engine.build_navigator = lambda *a: models.append(real(*a)) or models[-1]
    _first_12_episodes(engine)
    nav_world = NavWorld(data)
    stores = Stores(bev=FakeBev(nav_world), pano=FakePano(nav_world))
    cfg = load_config(None, DDP + ["train.batch_size=2"])
    train(cfg, data, "r2r", stores, f"{root}/ddp", stop_after=2, **QUIET)
    os.environ["MASTER_PORT"] = str(ports[1])  # a new process group for the resumed run
    train(cfg, data, "r2r", stores, f"{root}/ddp", resume=True, **QUIET)
    torch.save(models[-1].state_dict(), f"{root}/weights{rank}.pt")


def test_ddp_two_processes_equal_one_process_with_the_global_batch(nav, tiny_world, tmp_path):
    """Gloo DDP, 2 processes x 2 episodes, interrupted and resumed: every process ends with the same weights, and
    the loss curve and weights are those of 1 process x 4 episodes (the same episodes per step, gradients averaged,
    the loss a mean over episodes)."""
    ddp_spawn.require_gloo()
    ddp_spawn.spawn(_ddp_worker, (2, ddp_spawn.free_ports(2), str(tmp_path), str(tiny_world)), nprocs=2)
    world, stores = nav
    from bsg.navigator import engine

    real = _first_12_episodes(engine)
    try:
        train(load_config(None, DDP + ["train.batch_size=4"]), tiny_world, "r2r", stores, tmp_path / "one", **QUIET)
    finally:
        engine.training_episodes = real

    def curve(run):
        return [
            (r["step"], r["loss"], r["grad_norm"])
            for r in map(json.loads, (run / "log.jsonl").read_text().splitlines())
            if "loss" in r
        ]

    ddp, one = np.array(curve(tmp_path / "ddp")), np.array(curve(tmp_path / "one"))
    assert ddp[:, 0].tolist() == one[:, 0].tolist() == [1, 2, 3, 4]
    np.testing.assert_allclose(ddp[:, 1], one[:, 1], rtol=1e-5)  # the loss: a mean over the 4 episodes
    np.testing.assert_allclose(ddp[:, 2], one[:, 2], rtol=1e-5)  # the norm of the averaged (not summed) gradient
    w0, w1 = torch.load(tmp_path / "weights0.pt"), torch.load(tmp_path / "weights1.pt")
    assert all(torch.equal(w0[k], w1[k]) for k in w0)  # the averaged gradients: the same update everywhere
    ckpt = load_checkpoint(tmp_path / "ddp" / "last.pt", kind="nav")
    assert ckpt["step"] == 4 and len(ckpt["rng"]) == 2 and ckpt["world_size"] == 2
    assert all(torch.equal(ckpt["model"][k], w0[k]) for k in w0)  # process 0 wrote the checkpoint
    single = load_checkpoint(tmp_path / "one" / "last.pt", kind="nav")["model"]
    # the same weights up to Adam's normalisation of rounding noise: a parameter with (almost) no gradient, e.g. an
    # attention key bias or a score head's output bias, still moves by up to lr per step, in a noise-driven direction
    flat = torch.cat([single[k].flatten() for k in w0])
    assert torch.linalg.norm(torch.cat([w0[k].flatten() for k in w0]) - flat) < 1e-3 * torch.linalg.norm(flat)
    assert json.loads((tmp_path / "ddp" / "run.json").read_text())["world_size"] == 2
    assert any("val/sr" in json.loads(x) for x in (tmp_path / "ddp" / "log.jsonl").read_text().splitlines())


def test_missing_store_is_a_clear_error(nav, tiny_world, tmp_path):
    world, stores = nav
    cfg = load_config(None, SMALL + ["policy.branch=full"])
    with pytest.raises(InputError, match="needs a panoramic store"):
        train(cfg, tiny_world, "r2r", Stores(bev=stores.bev), tmp_path / "x", **QUIET)
    with pytest.raises(InputError, match="policy.branch"):
        load_config(None, ["policy.branch=both"])


def test_the_r4r_teachers_on_a_reference_path_with_a_loop():
    """R4R joins two paths, so a reference path can come back to a node (here b: a b c b d). ``nearest`` heads for
    the node after the last visit of the current one (a shortcut past the loop), ``ordered`` walks the path in its
    order; off the path, ``nearest`` heads for the nearest reference node, ``ordered`` for the next one not walked."""
    import networkx as nx

    from bsg.nav.graph import ScanGraph

    g = nx.Graph()
    for name, x, y in [("a", 0, 0), ("b", 1, 0), ("c", 1, 1), ("d", 2, 0), ("e", 0, 1), ("f", 2, 1)]:
        g.add_node(name, position=(float(x), float(y), 0.0))
    for u, v in [("a", "b"), ("b", "c"), ("b", "d"), ("a", "e"), ("e", "c"), ("c", "f"), ("f", "d")]:
        g.add_edge(u, v, weight=float(np.linalg.norm(np.subtract(g.nodes[u]["position"], g.nodes[v]["position"]))))
    graph = ScanGraph.from_networkx("loop", g)
    ep = Episode("1_0", "loop", ("a", "b", "c", "b", "d"), 0.0, "go", 1, True)

    def walk(path):
        """The map after visiting ``path`` in order; its last node is here."""
        tmap = TopoMap()
        for t, vp in enumerate(path, 1):
            i = graph.index[vp]
            nb = graph.neighbours(i)
            tmap.visit(vp, graph.positions[i], t, [graph.ids[j] for j in nb], graph.positions[nb])
        return tmap, tmap.index[path[-1]]

    def target(path, teacher):
        tmap, here = walk(path)
        t = demonstrator_target(ep, graph, tmap, here, True, teacher)
        return "stop" if t == 0 else tmap.ids[t - 1]

    assert target(["a", "b"], "nearest") == "d"  # after b's last visit on the path: the loop b c b skipped
    assert target(["a", "b"], "ordered") == "c"
    assert target(["a", "b", "c"], "ordered") == "d"  # b already walked: on to d
    assert target(["a", "b", "c", "b", "d"][:3] + ["f", "d"], "ordered") == "stop"  # every node walked, at the goal
    # off the path at f after a b c: nearest heads for c (visited; the detour through e ties with d and comes
    # first), ordered for d, the next reference node not walked
    assert target(["a", "b", "c", "f"], "nearest") == "e"
    assert target(["a", "b", "c", "f"], "ordered") == "d"
    r2r = Episode("2_0", "loop", ("a", "b", "d"), 0.0, "go", 2, True)
    tmap, here = walk(["a"])
    assert demonstrator_target(r2r, graph, tmap, here, False, "ordered") == 1 + tmap.index["b"]  # R2R: the goal
