"""The LSS view transformer: voxel pooling, frustum geometry against m3d2.geometry, outputs, training, CLI."""

import json

import numpy as np
import pytest
import torch

from bsg.cli import main as bsg_main
from bsg.det.checkpoint import load_model
from bsg.det.config import DetConfig, apply_overrides, load_config
from bsg.det.engine import train
from bsg.det.lss import LSSEncoder, depth_bin_centres, feature_pixel_centres, voxel_pool
from bsg.det.model import build_model
from bsg.det.projection import bev_cell_centres, project_to_cameras, unproject_to_ego
from bsg.det.toy import ToyReader, horizontal_rig
from bsg.features import BevStore
from m3d2.errors import InputError
from m3d2.geometry import project_points, rotation_z

LSS = ["model.view_transformer=lss"]
GRID = dict(bev_h=11, bev_w=11, x_range=(-5.0, 5.0), y_range=(-5.0, 5.0))


def encoder(dim=4, z_range=(-1.0, 2.0)):
    return LSSEncoder(dim, **GRID, z_range=z_range, depth_range=(1.0, 10.0), depth_step=0.5)


def batch_rig(K, cam2ego):
    return torch.from_numpy(K).float()[None], torch.from_numpy(cam2ego).float()[None]


def test_config_selects_the_view_transformer_and_checks_the_bins():
    m = DetConfig().model
    assert (m.view_transformer, m.depth_range, m.depth_step) == ("bevformer", (1.0, 10.0), 0.5)  # the paper's model
    for bad, match in [
        ("model.view_transformer=voxel", "bevformer, lss or bevdepth"),
        ("model.depth_step=0.4", "whole number of bins"),
        ("model.depth_step=0", "whole number of bins"),
        ("model.depth_range=[0, 10]", "0 < low < high"),
    ]:
        with pytest.raises(InputError, match=match):
            apply_overrides(DetConfig(), [bad])


def test_voxel_pool_equals_a_brute_force_scatter():
    g = torch.Generator().manual_seed(0)
    values = torch.randn(2, 40, 3, generator=g, dtype=torch.float64, requires_grad=True)
    cells = torch.randint(-1, 7, (2, 40), generator=g)  # -1: dropped
    out = voxel_pool(values, cells, 7)
    expected = torch.zeros(2, 7, 3, dtype=torch.float64)
    for b in range(2):
        for p in range(40):
            if cells[b, p] >= 0:
                expected[b, cells[b, p]] += values[b, p].detach()
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-12)
    w = torch.randn(2, 7, 3, generator=g, dtype=torch.float64)
    (out * w).sum().backward()  # a kept point gets its cell's gradient, a dropped one none
    for b in range(2):
        for p in range(40):
            want = w[b, cells[b, p]] if cells[b, p] >= 0 else torch.zeros(3, dtype=torch.float64)
            torch.testing.assert_close(values.grad[b, p], want, rtol=0, atol=0)


def test_depth_bins_and_feature_pixels_hand_values():
    bins = depth_bin_centres((1.0, 10.0), 0.5)
    assert len(bins) == 18 and bins[0] == 1.25 and bins[-1] == 9.75
    px = feature_pixel_centres((2, 3), (16, 24))  # stride 8: centres at 4, 12, 20 (u) and 4, 12 (v)
    assert px.tolist() == [[4, 4], [12, 4], [20, 4], [4, 12], [12, 12], [20, 12]]


def test_a_point_at_a_known_depth_lands_in_the_cell_the_builder_predicts():
    """Camera 2 of the rig looks along yaw 120 degrees; at 88 x 72 and stride 8 feature cell (4, 5) is centred on
    the principal point, so bin 4 (3.25 m) of its ray is the ego point 3.25 m straight ahead of the camera: the
    pixel and depth m3d2.geometry gives, seen by camera 2 only (as the reference points), in BEV cell
    row 8 / column 3 (the cell whose centre is nearest)."""
    K, cam2ego = horizontal_rig(88, 72)
    point = 3.25 * np.array([np.cos(np.deg2rad(120)), np.sin(np.deg2rad(120)), 0.0])  # (-1.625, 2.815, 0)
    uv, depth = project_points(K[2], cam2ego[2], point[None])
    np.testing.assert_allclose(uv[0], [44, 36], atol=1e-9)
    np.testing.assert_allclose(depth[0], 3.25, atol=1e-12)
    _, seen = project_to_cameras(torch.from_numpy(point[None]).float(), *batch_rig(K, cam2ego), (72, 88))
    assert seen[0, :, 0].tolist() == [False, False, True, False, False, False]
    centres = bev_cell_centres(11, 11, (-5.0, 5.0), (-5.0, 5.0)).numpy()
    cell = 8 * 11 + 3
    assert np.all(np.abs(centres[cell] - point[:2]) < 10 / 11 / 2)

    enc = encoder()
    Kt, ct = batch_rig(K, cam2ego)
    cells = enc.frustum_cells(Kt, ct, (72, 88), (9, 11))  # (1, 6, 18, 9, 11)
    assert cells.shape == (1, 6, 18, 9, 11) and cells[0, 2, 4, 4, 5] == cell
    # splat: all depth on bin 4, context only on that feature cell of camera 2 -> one BEV cell gets it all
    depth = torch.zeros(1, 6, 18, 9, 11)
    depth[:, :, 4] = 1.0
    context = torch.zeros(1, 6, 4, 9, 11)
    context[0, 2, :, 4, 5] = torch.tensor([1.0, 2.0, 3.0, 4.0])
    bev = enc.splat(depth, context, Kt, ct, (72, 88))
    assert bev.shape == (1, 121, 4)
    assert bev[0, cell].tolist() == [1.0, 2.0, 3.0, 4.0] and bev[0].abs().sum() == 10.0


def tilted_rig(seed=0):
    """The six cameras turned, tilted by 0.3 rad and moved off the ego origin, with varied intrinsics."""
    rng = np.random.default_rng(seed)
    K, cam2ego = horizontal_rig(64, 48)
    tilt = np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    for k in range(6):
        K[k, 0, 0], K[k, 1, 1], K[k, 0, 2] = rng.uniform(30, 60), rng.uniform(30, 60), rng.uniform(25, 40)
        cam2ego[k, :3, :3] = rotation_z(rng.uniform(-0.3, 0.3)) @ cam2ego[k, :3, :3] @ tilt
        cam2ego[k, :3, 3] = rng.uniform(-0.3, 0.3, 3)
    return K, cam2ego


def test_every_frustum_point_agrees_with_m3d2_geometry_and_the_grid():
    """On a tilted, off-centre rig: each frustum point projects back (m3d2.geometry) to its feature cell's centre
    pixel at its bin's depth, and its BEV cell is the one whose centre lies within half a cell (or none, when it
    is outside the grid or the z range)."""
    K, cam2ego = tilted_rig()
    enc = encoder(z_range=(-0.5, 1.0))
    Kt, ct = (torch.from_numpy(a)[None] for a in (K, cam2ego))  # float64
    pixels = feature_pixel_centres((6, 8), (48, 64)).double()
    points = unproject_to_ego(pixels, enc.depth_bins.double(), Kt, ct)[0].numpy()  # (6, 18, 48, 3)
    cells = enc.frustum_cells(Kt, ct, (48, 64), (6, 8))[0].reshape(6, 18, 48).numpy()
    centres = bev_cell_centres(11, 11, (-5.0, 5.0), (-5.0, 5.0)).double().numpy()
    half = 10 / 11 / 2
    for k in range(6):
        for d in range(18):
            uv, depth = project_points(K[k], cam2ego[k], points[k, d])
            np.testing.assert_allclose(uv, pixels.numpy(), atol=1e-9)
            np.testing.assert_allclose(depth, enc.depth_bins[d].item(), atol=1e-9)
            near = np.all(np.abs(points[k, d, :, None, :2] - centres[None]) < half, axis=-1)  # (48, 121)
            in_z = (points[k, d, :, 2] >= -0.5) & (points[k, d, :, 2] < 1.0)
            expected = np.where(near.any(1) & in_z, near.argmax(1), -1)
            np.testing.assert_array_equal(cells[k, d], expected)
    assert (cells >= 0).any() and (cells < 0).any()


def rig(B=2, hw=(48, 64)):
    K, cam2ego = horizontal_rig(hw[1], hw[0])
    K = torch.from_numpy(K).float()[None].repeat(B, 1, 1, 1)
    cam2ego = torch.from_numpy(cam2ego).float()[None].repeat(B, 1, 1, 1)
    images = torch.randint(0, 256, (B, 6, 3, *hw), generator=torch.Generator().manual_seed(0), dtype=torch.uint8)
    return K, cam2ego, images


@pytest.mark.parametrize("train_mode", [False, True])
def test_lss_outputs_have_bevformers_shapes_plus_the_depth_distribution(train_mode):
    dense = ["model.perspective_aux=true", "model.bev_aux=true"]
    K, cam2ego, images = rig()
    outs = {}
    for name, extra in (("bevformer", []), ("lss", LSS)):
        model = build_model(load_config("det_tiny", dense + extra)).train(train_mode)
        with torch.no_grad():
            outs[name] = model(K, cam2ego, images=images)
    a, b = outs["bevformer"], outs["lss"]
    assert set(b) == set(a) | {"depth_probs"}
    assert all(a[k].shape == b[k].shape for k in a)
    assert b["depth_probs"].shape == (2, 6, 18, 6, 8)  # det_tiny: stride 8 on 48 x 64
    torch.testing.assert_close(b["depth_probs"].sum(2), torch.ones(2, 6, 6, 8))
    assert all(torch.isfinite(v).all() for v in b.values())


def test_lss_bev_is_invariant_to_the_order_of_the_cameras_and_takes_precomputed_features():
    torch.manual_seed(0)
    model = build_model(load_config("det_tiny", LSS)).eval()
    K, cam2ego, images = rig()
    perm = torch.tensor([4, 2, 0, 5, 1, 3])
    with torch.no_grad():
        a = model.encode_bev(K, cam2ego, images=images)
        b = model.encode_bev(K[:, perm], cam2ego[:, perm], images=images[:, perm])
    torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    model = build_model(load_config("det_tiny", [*LSS, "model.backbone=precomputed", "model.feature_channels=24"]))
    out = model.eval()(K, cam2ego, features=torch.randn(2, 6, 24, 3, 4), image_hw=(48, 64))
    assert out["bev"].shape == (2, 121, 32) and out["depth_probs"].shape == (2, 6, 18, 3, 4)


def test_bevformer_state_dict_is_unchanged_and_lss_replaces_only_the_encoder():
    a = build_model(load_config("det_tiny")).state_dict()
    b = build_model(load_config("det_tiny", LSS)).state_dict()
    assert [k for k in a if not k.startswith("encoder.")] == [k for k in b if not k.startswith("encoder.")]
    assert {k.split(".")[1] for k in a if k.startswith("encoder.")} == {"bev_embed", "row_embed", "col_embed", "layers"}
    assert {k.split(".")[1] for k in b if k.startswith("encoder.")} == {"depth_net", "bev_conv", "norm"}


def losses(run):
    return [r["loss"] for r in map(json.loads, open(run / "log.jsonl")) if "loss" in r]


@pytest.mark.parametrize("view", ["bevformer", "lss"])
def test_each_view_transformer_trains_on_the_toy_world(view, tmp_path):
    torch.set_num_threads(1)
    reader = ToyReader({"train": 4}, image_size=(48, 64), seed=1)
    over = [f"model.view_transformer={view}", "train.max_steps=30", "train.eval_every=1000", "train.ckpt_every=1000",
            "optim.lr=5e-3", "optim.warmup_steps=5"]  # fmt: skip
    train(load_config("det_tiny", over), reader, tmp_path, progress=False, echo=lambda s: None)
    curve = losses(tmp_path)
    assert len(curve) == 30 and np.isfinite(curve).all()
    assert np.mean(curve[-5:]) < 0.6 * np.mean(curve[:5])


def test_cli_trains_predicts_and_extracts_bev_with_lss(built, tmp_path, capsys):
    run = tmp_path / "run"
    args = ["--config", "det_tiny", "--no-progress", "--set", "model.view_transformer=lss", "--set",
            "train.max_steps=2", "--set", "train.eval_every=1000", "--set", "train.ckpt_every=1000"]  # fmt: skip
    assert bsg_main(["train-det", "--shards", str(built), "--out", str(run), *args]) == 0
    model, cfg = load_model(run / "last.pt")
    assert cfg.model.view_transformer == "lss" and isinstance(model.encoder, LSSEncoder)
    assert all(np.isfinite(losses(run)))
    common = ["--ckpt", str(run / "last.pt"), "--shards", str(built), "--split", "val_unseen", "--workers", "0"]
    capsys.readouterr()
    assert bsg_main(["predict", *common, "-o", str(tmp_path / "p.parquet")]) == 0
    assert "predict: " in capsys.readouterr().err  # the progress bar, unless --no-progress
    assert bsg_main(["predict", *common, "-o", str(tmp_path / "q.parquet"), "--no-progress"]) == 0
    assert bsg_main(["extract-bev", *common, "-o", str(tmp_path / "bev"), "--no-progress"]) == 0
    assert "predict" not in capsys.readouterr().err  # neither bar was drawn
    store = BevStore(tmp_path / "bev")
    assert store.features.shape[1:] == (121, 32) and np.isfinite(store.features).all()
    np.testing.assert_array_equal(store.cell_centres, model.encoder.cell_centres.numpy())
    assert store.meta["checkpoint"] == "../run/last.pt"  # relative to the store: no absolute path in an output
