"""BEVDepth: depth-bin targets, the depth BCE, the camera-aware depth net, training on a world built with depth."""

import json
import math

import numpy as np
import pytest
import torch
from build_fixtures import build

from bsg.cli import main as bsg_main
from bsg.det.augment import mirror_viewpoint, rotate_viewpoint
from bsg.det.bevdepth import BEVDepthEncoder, camera_inputs
from bsg.det.checkpoint import load_model
from bsg.det.config import DetConfig, apply_overrides, load_config
from bsg.det.data import build_dataset, collate, open_reader
from bsg.det.depth_loss import IGNORE, DepthCriterion, DepthTargets, depth_bce, depth_bin_targets
from bsg.det.losses import build_criterion, weighted_total
from bsg.det.model import build_model
from bsg.det.toy import horizontal_rig
from m3d2.errors import InputError

BEVDEPTH = ["model.view_transformer=bevdepth"]
BINS = dict(depth_range=(1.0, 10.0), depth_step=0.5)  # 18 bins of 0.5 m from 1 m


@pytest.fixture(scope="module")
def depth_built(build_world, tmp_path_factory):
    """The tiny world built with ``--with-depth``."""
    out = tmp_path_factory.mktemp("bevdepth_built") / "out"
    build(build_world, out, with_depth=True)
    return out


def test_config_accepts_bevdepth_and_checks_the_depth_weight():
    cfg = apply_overrides(DetConfig(), BEVDEPTH)
    assert (cfg.model.view_transformer, cfg.loss.depth_weight) == ("bevdepth", 3.0)  # BEVDepth's weight
    with pytest.raises(InputError, match="bevformer, lss or bevdepth"):
        apply_overrides(DetConfig(), ["model.view_transformer=bevdepht"])
    with pytest.raises(InputError, match="loss.depth_weight"):
        apply_overrides(DetConfig(), ["loss.depth_weight=-1"])


def test_depth_bin_targets_of_a_hand_made_depth_map():
    nan, inf = float("nan"), float("inf")
    # one camera, 4 x 6 pixels, stride 2: 2 x 3 cells; each 2 x 2 patch below is one cell
    depth = np.array(
        [
            [2.0, 3.0, 0.0, 0.0, 0.7, 5.0],
            [0.0, 2.6, 0.0, 0.0, nan, 12.0],
            [9.9, 10.0, 10.0, 10.5, 1.0, 1.2],
            [11.0, 0.0, 0.0, 10.2, inf, 4.0],
        ]
    )[None]
    got = depth_bin_targets(depth, (2, 3), 2, **BINS)
    # min valid 2.0 -> bin 2; no valid pixel; min 0.7 < 1 m (the farther 5 m does not count); 9.9 -> bin 17;
    # min 10.0 = the top of the range; 1.0 -> bin 0
    np.testing.assert_array_equal(got, [[[2, IGNORE, IGNORE], [17, IGNORE, 0]]])
    assert got.dtype == np.int64
    # an image not a multiple of the stride: the last row of cells sees the image's last row only
    odd = np.concatenate([depth, np.full((1, 1, 6), 3.3)], axis=1)  # 5 x 6 -> 3 x 3 cells
    got = depth_bin_targets(odd, (3, 3), 2, **BINS)
    np.testing.assert_array_equal(got[0, 2], [4, 4, 4])  # floor((3.3 - 1) / 0.5)
    np.testing.assert_array_equal(got[:, :2], depth_bin_targets(depth, (2, 3), 2, **BINS))


def test_depth_targets_resize_by_nearest_and_mirror_with_the_images():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 11.0, (6, 24, 32)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.3] = 0.0
    make = DepthTargets(stride=4, **BINS)
    same = make(depth, (24, 32))
    assert same.shape == (6, 6, 8) and same.dtype == torch.int64
    np.testing.assert_array_equal(same.numpy(), depth_bin_targets(depth, (6, 8), 4, **BINS))
    up = make(np.repeat(np.repeat(depth, 2, axis=1), 2, axis=2), (24, 32))  # nearest undoes a 2x repeat
    torch.testing.assert_close(up, same, rtol=0, atol=0)
    torch.testing.assert_close(make(depth, (24, 32), mirror=True), same.flip(-1), rtol=0, atol=0)


def probs_of(logits):
    return torch.as_tensor(logits, dtype=torch.float64).softmax(dim=-3)


def test_depth_bce_equals_a_hand_computed_value():
    probs = torch.tensor([0.2, 0.5, 0.3], dtype=torch.float64).view(3, 1, 1).repeat(1, 1, 2)  # (D=3, 1, 2)
    probs[:, 0, 1] = torch.tensor([0.6, 0.3, 0.1], dtype=torch.float64)
    one_valid = torch.tensor([[1, IGNORE]])
    expected = -(math.log(0.8) + math.log(0.5) + math.log(0.7))
    assert depth_bce(probs, one_valid, across_ranks=False).item() == pytest.approx(expected, rel=1e-12)
    both = torch.tensor([[1, 0]])
    second = -(math.log(0.6) + math.log(0.7) + math.log(0.9))
    assert depth_bce(probs, both, across_ranks=False).item() == pytest.approx((expected + second) / 2, rel=1e-12)


def test_depth_loss_ignores_invalid_cells_and_is_zero_without_any():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 6, 18, 3, 4, generator=g, dtype=torch.float64)
    target = torch.randint(-1, 18, (2, 6, 3, 4), generator=g)
    invalid = target < 0
    assert invalid.any() and (~invalid).any()
    other = torch.where(invalid[:, :, None], torch.randn(logits.shape, generator=g, dtype=torch.float64), logits)
    a = depth_bce(probs_of(logits), target, across_ranks=False)
    b = depth_bce(probs_of(other), target, across_ranks=False)
    assert a.item() == pytest.approx(b.item(), rel=1e-12) and a.item() > 0
    x = logits.clone().requires_grad_(True)
    depth_bce(probs_of(x), target, across_ranks=False).backward()
    assert (x.grad.abs().sum(2)[invalid] == 0).all() and (x.grad.abs().sum(2)[~invalid] > 0).all()
    x = logits.clone().requires_grad_(True)
    none = depth_bce(probs_of(x), torch.full_like(target, IGNORE), across_ranks=False)
    none.backward()
    assert none.item() == 0.0 and torch.isfinite(x.grad).all()
    criterion = DepthCriterion()
    out = {"depth_probs": probs_of(logits)}
    assert criterion(out, [{"labels": torch.zeros(0)}] * 2, across_ranks=False) == {}  # validation: no depth read
    terms = criterion(out, [{"depth_target": t} for t in target], across_ranks=False)
    assert terms["loss_depth"].item() == pytest.approx(a.item(), rel=1e-12)


def test_camera_inputs_ignore_ego_turns_and_follow_mirrors():
    K, cam2ego = horizontal_rig(64, 48)
    boxes = np.zeros((0, 7))
    base = camera_inputs(torch.from_numpy(K), torch.from_numpy(cam2ego), (48, 64))
    assert base.shape == (6, 8)
    turned, _ = rotate_viewpoint(cam2ego, boxes, 0.7)
    torch.testing.assert_close(camera_inputs(torch.from_numpy(K), torch.from_numpy(turned), (48, 64)), base)
    images = np.zeros((6, 48, 64, 3), np.uint8)
    _, K_m, cam2ego_m, _ = mirror_viewpoint(images, K, cam2ego, boxes)
    mirrored = camera_inputs(torch.from_numpy(K_m), torch.from_numpy(cam2ego_m), (48, 64))
    expected = base.clone()
    expected[:, 2] = 1 - base[:, 2]  # cx -> W - cx
    expected[:, 4] = -base[:, 4]  # the up axis's camera x flips with the image
    torch.testing.assert_close(mirrored, expected)


def rig(B=2, hw=(48, 64)):
    K, cam2ego = horizontal_rig(hw[1], hw[0])
    K = torch.from_numpy(K).float()[None].repeat(B, 1, 1, 1)
    cam2ego = torch.from_numpy(cam2ego).float()[None].repeat(B, 1, 1, 1)
    images = torch.randint(0, 256, (B, 6, 3, *hw), generator=torch.Generator().manual_seed(0), dtype=torch.uint8)
    return K, cam2ego, images


@pytest.mark.parametrize("train_mode", [False, True])
def test_bevdepth_outputs_have_lss_shapes_and_lss_keeps_its_parameters(train_mode):
    K, cam2ego, images = rig()
    outs, states = {}, {}
    for view in ("lss", "bevdepth"):
        torch.manual_seed(0)
        model = build_model(load_config("det_tiny", [f"model.view_transformer={view}"])).train(train_mode)
        states[view] = model.state_dict()
        with torch.no_grad():
            outs[view] = model(K, cam2ego, images=images)
    a, b = outs["lss"], outs["bevdepth"]
    assert set(a) == set(b) and all(a[k].shape == b[k].shape for k in a)
    assert b["depth_probs"].shape == (2, 6, 18, 6, 8)
    torch.testing.assert_close(b["depth_probs"].sum(2), torch.ones(2, 6, 6, 8))
    assert all(torch.isfinite(v).all() for v in b.values())
    extra = {k.split(".")[1] for k in states["bevdepth"] if k not in states["lss"]}
    assert extra == {"depth_gate", "context_gate"} and set(states["lss"]) <= set(states["bevdepth"])
    assert isinstance(build_model(load_config("det_tiny", BEVDEPTH)).encoder, BEVDepthEncoder)


def test_a_build_without_depth_is_a_one_line_error(built):
    cfg = load_config("det_tiny", BEVDEPTH)
    reader = open_reader(built)
    with pytest.raises(InputError, match=rf"--shards {built}: the build has no depth .*--with-depth"):
        build_dataset(cfg, reader, reader.keys("train"), train=True)
    build_dataset(cfg, reader, reader.keys("train"))  # validation and prediction read no depth
    build_dataset(apply_overrides(cfg, ["loss.depth_weight=0"]), reader, reader.keys("train"), train=True)


def test_dataset_depth_targets_mirror_with_the_images(depth_built):
    reader = open_reader(depth_built)
    keys = reader.keys("train")[:1]
    cfg = load_config("det_tiny", BEVDEPTH)
    plain = build_dataset(cfg, reader, keys, train=True)[0]
    assert plain["depth_target"].shape == (6, 6, 8) and (plain["depth_target"] >= 0).any()
    mirrored = build_dataset(apply_overrides(cfg, ["data.mirror_prob=1"]), reader, keys, train=True)[0]
    torch.testing.assert_close(mirrored["images"], plain["images"].flip(-1), rtol=0, atol=0)
    torch.testing.assert_close(mirrored["depth_target"], plain["depth_target"].flip(-1), rtol=0, atol=0)
    assert "depth_target" in collate([plain, mirrored])["targets"][1]


def test_bevdepth_overfits_the_depth_of_one_viewpoint(depth_built):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = load_config("det_tiny", BEVDEPTH)
    reader = open_reader(depth_built)
    batch = collate([build_dataset(cfg, reader, reader.keys("train")[:1], train=True)[0]])
    model = build_model(cfg).train()
    criterion, weights = build_criterion(cfg)
    optimizer = torch.optim.Adam(model.parameters(), lr=5e-3)
    curve = []
    for _ in range(25):
        terms = criterion(model(batch["K"], batch["cam2ego"], images=batch["images"]), batch["targets"])
        loss = weighted_total(terms, weights)
        assert torch.isfinite(loss)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        curve.append(terms["loss_depth"].item())
    assert np.mean(curve[-3:]) < 0.7 * np.mean(curve[:3])


def test_cli_trains_bevdepth_and_predicts_and_extracts_bev_without_depth(depth_built, built, tmp_path):
    run = tmp_path / "run"
    args = ["--config", "det_tiny", "--no-progress", "--set", "model.view_transformer=bevdepth", "--set",
            "train.max_steps=2", "--set", "train.eval_every=1000", "--set", "train.ckpt_every=1000"]  # fmt: skip
    assert bsg_main(["train-det", "--shards", str(depth_built), "--out", str(run), *args]) == 0
    log = [r for r in map(json.loads, open(run / "log.jsonl")) if "loss" in r]
    assert log and all(np.isfinite([r["loss"], r["loss_depth"]]).all() for r in log)
    model, cfg = load_model(run / "last.pt")
    assert cfg.model.view_transformer == "bevdepth" and isinstance(model.encoder, BEVDepthEncoder)
    # the build without depth: inference is camera-only
    common = ["--ckpt", str(run / "last.pt"), "--shards", str(built), "--split", "val_unseen", "--workers", "0"]
    assert bsg_main(["predict", *common, "-o", str(tmp_path / "p.parquet")]) == 0
    assert bsg_main(["extract-bev", *common, "-o", str(tmp_path / "bev")]) == 0
