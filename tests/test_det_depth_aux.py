"""``model.dense_depth_aux``: the BEVFormer-style model's training-only depth-bin head on the image features,
supervised from the depth images of a ``--with-depth`` build with BEVDepth's targets and BCE."""

import hashlib
import json

import numpy as np
import pytest
import torch
from build_fixtures import build

from bsg.cli import main as bsg_main
from bsg.det.checkpoint import load_model
from bsg.det.config import DetConfig, apply_overrides, load_config
from bsg.det.data import build_dataset, collate, open_reader
from bsg.det.depth_loss import IGNORE, DepthCriterion, build_depth_targets, uses_depth
from bsg.det.losses import build_criterion, weighted_total
from bsg.det.model import build_model
from bsg.det.perspective import DepthAuxHead
from bsg.det.toy import horizontal_rig
from m3d2.errors import InputError

AUX = ["model.dense_depth_aux=true"]


@pytest.fixture(scope="module")
def depth_built(build_world, tmp_path_factory):
    """The tiny world built with ``--with-depth`` (as tests/test_det_bevdepth.py's)."""
    out = tmp_path_factory.mktemp("depth_aux_built") / "out"
    build(build_world, out, with_depth=True)
    return out


def rig(B=2, hw=(48, 64)):
    K, cam2ego = horizontal_rig(hw[1], hw[0])
    K = torch.from_numpy(K).float()[None].repeat(B, 1, 1, 1)
    cam2ego = torch.from_numpy(cam2ego).float()[None].repeat(B, 1, 1, 1)
    images = torch.randint(0, 256, (B, 6, 3, *hw), generator=torch.Generator().manual_seed(0), dtype=torch.uint8)
    return K, cam2ego, images


def seeded(overrides=(), train_mode=False):
    torch.manual_seed(0)  # the decoder the pins below were taken with (the default since is the deformable one)
    model = build_model(load_config("det_tiny", ["model.decoder_attention=global", *overrides])).train(train_mode)
    with torch.no_grad():
        return model, model(*rig()[:2], images=rig()[2])


def test_config_is_off_by_default_and_refuses_lss_bevdepth_and_no_depth_weight():
    cfg = DetConfig()
    assert not cfg.model.dense_depth_aux and not uses_depth(cfg)
    assert uses_depth(apply_overrides(cfg, AUX))  # the train split reads depth, weight loss.depth_weight
    for view in ("lss", "bevdepth"):
        with pytest.raises(InputError, match="model.dense_depth_aux.*bevformer"):
            apply_overrides(cfg, [*AUX, f"model.view_transformer={view}"])
    with pytest.raises(InputError, match="loss.depth_weight.*dense_depth_aux"):
        apply_overrides(cfg, [*AUX, "loss.depth_weight=0"])


def test_targets_of_a_hand_made_depth_map_match_the_expected_bins():
    cfg = load_config("det_tiny", AUX)  # 3 stages: stride 8; 48 x 64 images: 6 x 8 cells of 18 bins of 0.5 m
    make = build_depth_targets(cfg)
    assert make.stride == 8
    depth = np.zeros((1, 96, 128), np.float32)  # the source at twice the network's size; 0: no reading
    depth[0, 0:16, 0:16] = 2.3  # cell (0, 0): bin floor((2.3 - 1) / 0.5) = 2
    depth[0, 0:16, 16:32] = 4.0
    depth[0, 0, 16] = 1.6  # cell (0, 1): the nearest surface (a pixel nearest-resizing keeps) -> bin 1
    depth[0, 16:32, 0:16] = 10.2  # cell (1, 0): beyond the last bin -> ignored
    depth[0, 80:96, 112:128] = 9.99  # cell (5, 7): the last bin, 17
    expected = np.full((1, 6, 8), IGNORE)
    expected[0, 0, 0], expected[0, 0, 1], expected[0, 5, 7] = 2, 1, 17
    np.testing.assert_array_equal(make(depth, (48, 64)).numpy(), expected)
    np.testing.assert_array_equal(make(depth, (48, 64), mirror=True).numpy(), expected[:, :, ::-1])
    # the targets cover the head's feature maps exactly
    _, out = seeded(AUX, train_mode=True)
    assert out["depth_probs"].shape == (2, 6, 18, 6, 8)
    torch.testing.assert_close(out["depth_probs"].sum(2), torch.ones(2, 6, 6, 8))


# Pinned before the switch existed (det_tiny, torch.manual_seed(0), the rig above, eval mode): the state-dict
# keys (sha256 of their names, one per line) and the sums of the outputs.
PINNED_KEYS = (103, "d87e2f1ebb51760e")
PINNED_SUMS = {"logits": -3744.4064602851868, "codes": -20.37309455871582}


def test_switch_off_keeps_todays_state_dict_and_outputs_and_on_adds_only_its_head():
    off, out_off = seeded()
    keys = list(off.state_dict())
    assert (len(keys), hashlib.sha256("\n".join(keys).encode()).hexdigest()[:16]) == PINNED_KEYS
    assert set(out_off) == {"logits", "codes", "bev"}
    for name, value in PINNED_SUMS.items():
        assert out_off[name].double().sum().item() == pytest.approx(value, rel=1e-5)
    on, out_on = seeded(AUX)
    state_on, state_off = on.state_dict(), off.state_dict()
    assert {k.split(".")[0] for k in state_on if k not in state_off} == {"depth_aux"}
    assert set(state_off) <= set(state_on) and isinstance(on.depth_aux, DepthAuxHead)
    for k, v in state_off.items():  # the head is built last: every other initial weight is unchanged
        torch.testing.assert_close(state_on[k], v, rtol=0, atol=0)
    assert set(out_on) == set(out_off)  # inference is camera-only, its outputs unchanged
    for k, v in out_off.items():
        torch.testing.assert_close(out_on[k], v, rtol=0, atol=0)
    _, train_off = seeded(train_mode=True)
    _, train_on = seeded(AUX, train_mode=True)
    assert set(train_on) - set(train_off) == {"depth_probs"}


def test_targets_stay_aligned_under_turns_and_mirrors(depth_built):
    reader = open_reader(depth_built)
    keys = reader.keys("train")[:4]
    cfg = load_config("det_tiny", [*AUX, "train.seed=1"])
    plain = build_dataset(cfg, reader, keys, train=True)
    augment = ["data.max_rotation=180", "data.mirror_prob=0.5"]  # seed 1 mirrors items 1 and not 0, 2, 3
    turned = build_dataset(apply_overrides(cfg, augment), reader, keys, train=True)
    mirrors = []
    for i in range(len(keys)):
        a, b = plain[i], turned[i]
        mirrored = turned.augment.draw(0, i)[1]
        mirrors.append(mirrored)
        flip = (lambda x: x.flip(-1)) if mirrored else (lambda x: x)  # a turn leaves images and camera z alone
        assert (a["depth_target"] >= 0).any()
        torch.testing.assert_close(b["images"], flip(a["images"]), rtol=0, atol=0)
        torch.testing.assert_close(b["depth_target"], flip(a["depth_target"]), rtol=0, atol=0)
    assert any(mirrors) and not all(mirrors)


def test_depth_loss_is_finite_reaches_only_the_image_features_and_falls(depth_built):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = load_config("det_tiny", AUX)
    reader = open_reader(depth_built)
    batch = collate([build_dataset(cfg, reader, reader.keys("train")[:1], train=True)[0]])
    model = build_model(cfg).train()
    criterion, weights = build_criterion(cfg)
    assert any(isinstance(c, DepthCriterion) for c in criterion.dense) and weights["loss_depth"] == 3.0
    terms = criterion(model(batch["K"], batch["cam2ego"], images=batch["images"]), batch["targets"])
    terms["loss_depth"].backward()
    grads = {name.split(".")[0]: p.grad is not None and p.grad.abs().sum() > 0 for name, p in model.named_parameters()}
    assert grads == {"backbone": True, "encoder": False, "head": False, "depth_aux": True}
    optimizer = torch.optim.Adam(model.parameters(), lr=5e-3)
    curve = []
    for _ in range(20):
        terms = criterion(model(batch["K"], batch["cam2ego"], images=batch["images"]), batch["targets"])
        loss = weighted_total(terms, weights)
        assert torch.isfinite(loss)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        curve.append(terms["loss_depth"].item())
    assert np.mean(curve[-3:]) < 0.7 * np.mean(curve[:3])


def test_cli_trains_with_depth_then_predicts_without_and_refuses_a_build_without_depth(
    depth_built, built, tmp_path, capsys
):
    run = tmp_path / "run"
    args = ["--config", "det_tiny", "--no-progress", "--set", "model.dense_depth_aux=true", "--set",
            "train.max_steps=2", "--set", "train.eval_every=1000", "--set", "train.ckpt_every=1000"]  # fmt: skip
    assert bsg_main(["train-det", "--shards", str(depth_built), "--out", str(run), *args]) == 0
    log = [r for r in map(json.loads, open(run / "log.jsonl")) if "loss" in r]
    assert log and all(np.isfinite([r["loss"], r["loss_depth"]]).all() for r in log)
    model, cfg = load_model(run / "last.pt")
    assert cfg.model.dense_depth_aux and isinstance(model.depth_aux, DepthAuxHead)
    common = ["--ckpt", str(run / "last.pt"), "--shards", str(built), "--split", "val_unseen", "--workers", "0"]
    assert bsg_main(["predict", *common, "-o", str(tmp_path / "p.parquet")]) == 0  # camera-only inference
    assert bsg_main(["extract-bev", *common, "-o", str(tmp_path / "bev")]) == 0
    capsys.readouterr()
    assert bsg_main(["train-det", "--shards", str(built), "--out", str(tmp_path / "refused"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"--shards {built}: the build has no depth" in err and "model.dense_depth_aux=false" in err
