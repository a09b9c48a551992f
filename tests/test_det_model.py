"""Model-level contracts: camera masking, permutation invariance, precomputed features, AABB mode, timm lazily."""

import importlib.util

import pytest
import torch

from bsg.det.backbone import build_backbone
from bsg.det.config import load_config
from bsg.det.head import BEVDeformableAttention
from bsg.det.model import build_model
from bsg.det.projection import project_to_cameras
from bsg.det.toy import horizontal_rig


def rig(B=2, hw=(48, 64)):
    K, cam2ego = horizontal_rig(hw[1], hw[0])
    K = torch.from_numpy(K).float()[None].repeat(B, 1, 1, 1)
    cam2ego = torch.from_numpy(cam2ego).float()[None].repeat(B, 1, 1, 1)
    images = torch.randint(0, 256, (B, 6, 3, *hw), generator=torch.Generator().manual_seed(0), dtype=torch.uint8)
    return K, cam2ego, images


def test_cells_a_camera_does_not_see_ignore_its_image():
    torch.manual_seed(0)
    model = build_model(load_config("det_tiny", ["model.encoder_layers=1"])).eval()
    K, cam2ego, images = rig()
    changed = images.clone()
    changed[:, 3] = 255 - changed[:, 3]
    with torch.no_grad():
        a = model.encode_bev(K, cam2ego, images=images)
        b = model.encode_bev(K, cam2ego, images=changed)
    # camera 3 looks along -x: the cells at x > 0 have no reference point inside its image
    unseen = model.encoder.cell_centres[:, 0] > 0.5
    assert torch.equal(a[:, unseen], b[:, unseen])
    assert not torch.allclose(a[:, ~unseen], b[:, ~unseen])


def test_bev_is_invariant_to_the_order_of_the_cameras():
    torch.manual_seed(0)
    model = build_model(load_config("det_tiny", ["model.encoder_layers=2"])).eval()
    K, cam2ego, images = rig()
    perm = torch.tensor([4, 2, 0, 5, 1, 3])
    with torch.no_grad():
        a = model(K, cam2ego, images=images)
        b = model(K[:, perm], cam2ego[:, perm], images=images[:, perm])
    torch.testing.assert_close(a["bev"], b["bev"], rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(a["codes"], b["codes"], rtol=1e-4, atol=1e-4)


def test_precomputed_features_mode():
    cfg = load_config("det_tiny", ["model.backbone=precomputed", "model.feature_channels=24"])
    model = build_model(cfg).eval()
    K, cam2ego, _ = rig()
    feats = torch.randn(2, 6, 24, 3, 4)  # e.g. patch tokens of a 48 x 64 image at stride 16
    out = model(K, cam2ego, features=feats, image_hw=(48, 64))
    L, Q = cfg.model.decoder_layers, cfg.model.num_queries
    assert out["logits"].shape == (L, 2, Q, 17) and out["codes"].shape == (L, 2, Q, 8)
    assert out["bev"].shape == (2, 121, cfg.model.embed_dim)
    with pytest.raises(ValueError, match="image_hw"):
        model(K, cam2ego, features=feats)


def test_aabb_mode_predicts_yaw_zero():
    model = build_model(load_config("det_tiny", ["model.box_mode=aabb"])).eval()
    K, cam2ego, images = rig()
    codes = model(K, cam2ego, images=images)["codes"]
    assert torch.all(codes[..., 6] == 0) and torch.all(codes[..., 7] == 1)


def test_centres_stay_in_the_configured_range():
    cfg = load_config("det_tiny", ["model.x_range=[-2, 3]", "model.box_z_range=[-1, 1]"])
    K, cam2ego, images = rig()
    codes = build_model(cfg).eval()(K, cam2ego, images=images)["codes"]
    assert codes[..., 0].min() >= -2 and codes[..., 0].max() <= 3
    assert codes[..., 2].min() >= -1 and codes[..., 2].max() <= 1


@pytest.mark.skipif(importlib.util.find_spec("timm") is not None, reason="timm is installed")
def test_timm_backbone_needs_the_optional_dependency():
    with pytest.raises(ImportError, match=r"bsg-m3d2\[timm\]"):
        build_backbone(load_config("det_tiny", ["model.backbone=timm"]))


def test_grid_queries_start_at_the_cell_centres_and_heights():
    cfg = load_config(
        "det_tiny", ["model.query_init=grid", "model.grid_query_z=[-1.0, 0.0]", "model.query_content=bev"]
    )
    model = build_model(cfg).eval()
    head = model.head
    assert head.num_queries == 2 * 121
    ref = head.query_ref.weight.sigmoid() * head.box_span + head.box_lo  # (242, 3) ego metres
    centres = model.encoder.cell_centres
    torch.testing.assert_close(ref[0::2, :2], centres, atol=1e-5, rtol=0)
    torch.testing.assert_close(ref[1::2, :2], centres, atol=1e-5, rtol=0)
    assert torch.allclose(ref[0::2, 2], torch.tensor(-1.0), atol=1e-5) and torch.allclose(
        ref[1::2, 2], torch.tensor(0.0), atol=1e-5
    )
    K, cam2ego, images = rig()
    with torch.no_grad():
        codes = model(K, cam2ego, images=images)["codes"]
    assert codes.shape == (cfg.model.decoder_layers, 2, 242, 8)
    torch.testing.assert_close(
        codes[0, :, :, :3], ref[None].expand(2, -1, -1), atol=1e-4, rtol=0
    )  # untrained: at the anchors


def test_deformable_decoder_attention_reads_the_bev_bilinearly_at_the_reference_point():
    """With its projections the identity and no offsets, BEVFormer's decoder attention returns the BEV feature at
    the query's reference point: a cell's own feature at its centre (x along the columns, y along the rows), the
    mean of two neighbours half-way between them."""
    attn = BEVDeformableAttention(dim=8, num_heads=2, num_points=1, bev_h=3, bev_w=4)
    with torch.no_grad():
        for proj in (attn.value_proj, attn.output_proj):
            proj.weight.copy_(torch.eye(8))
            proj.bias.zero_()
        attn.sampling_offsets.weight.zero_()
        attn.sampling_offsets.bias.zero_()
    bev = torch.randn(1, 12, 8, generator=torch.Generator().manual_seed(0))
    cell = lambda h, w: bev[0, h * 4 + w]  # noqa: E731 (row-major, bsg.det.projection.bev_cell_centres)
    ref = torch.tensor([[[2.5 / 4, 1.5 / 3], [1.0 / 4, 2.5 / 3], [0.5 / 4, 1.0 / 3]]])  # (1, 3, 2)
    with torch.no_grad():
        out = attn(torch.randn(1, 3, 8), ref, bev)[0]
    torch.testing.assert_close(out[0], cell(1, 2))
    torch.testing.assert_close(out[1], (cell(2, 0) + cell(2, 1)) / 2)
    torch.testing.assert_close(out[2], (cell(0, 0) + cell(1, 0)) / 2)


def test_deformable_decoder_trains_its_offsets_and_leaves_the_global_one_as_it_was():
    torch.manual_seed(0)
    cfg = load_config("det_tiny", ["model.decoder_attention=deformable", "model.decoder_points=3"])
    model = build_model(cfg)
    K, cam2ego, images = rig()
    out = model(K, cam2ego, images=images)
    assert out["codes"].shape == (cfg.model.decoder_layers, 2, cfg.model.num_queries, 8)
    out["logits"][-1].sum().backward()  # (the box branches start at zero weight: no gradient through the codes yet)
    layer = model.head.layers[0].cross_attn
    assert isinstance(layer, BEVDeformableAttention) and layer.sampling_offsets.weight.grad.abs().sum() > 0
    # the key positional encoding of the global attention is kept (checkpoint keys, initial weights) but frozen:
    # nothing reads it, and DDP would wait for its gradients
    assert model.head.bev_pos.layers[0].weight.grad is None
    assert not any(p.requires_grad for p in model.head.bev_pos.parameters())
    # the global attention ignores decoder_points (its pinned state dict: tests/test_det_depth_aux.py)
    torch.manual_seed(0)
    a = build_model(load_config("det_tiny", ["model.decoder_attention=global"]))
    torch.manual_seed(0)
    b = build_model(load_config("det_tiny", ["model.decoder_attention=global", "model.decoder_points=7"]))
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    assert isinstance(a.head.layers[0].cross_attn, torch.nn.MultiheadAttention)
    assert all(p.requires_grad for p in a.head.bev_pos.parameters())


def test_decoder_image_attention_reads_the_cameras_that_see_the_reference_points():
    """With ``model.decoder_image_attention`` every decoder layer samples the camera features at the projections
    of its queries' reference points: the detections change with the image features, and a query whose
    reference point no camera sees reads nothing from them."""
    torch.manual_seed(0)
    cfg = load_config("det_tiny", ["model.decoder_image_attention=true", "model.decoder_layers=1"])
    model = build_model(cfg).eval()
    K, cam2ego, images = rig()
    with torch.no_grad():
        feats, hw = model.camera_features(images, None, None)
        bev = model.encode_bev(K, cam2ego, images=images)
        other = feats + torch.randn_like(feats)
        a = model.head(bev, (feats, K, cam2ego, hw))
        b = model.head(bev, (other, K, cam2ego, hw))
        uv, valid = project_to_cameras(model.head.query_ref.weight.sigmoid() * model.head.box_span
                                       + model.head.box_lo, K, cam2ego, hw)  # fmt: skip
    seen = valid.any(1)  # (B, Q): some camera sees the query's reference point
    assert seen.any() and (~seen).any()
    changed = (a["logits"][-1] - b["logits"][-1]).abs().amax(-1) > 1e-6  # (B, Q)
    assert torch.equal(changed, seen)
    with pytest.raises(ValueError, match="image_attention needs the cameras"):
        model.head(bev)
    plain = build_model(load_config("det_tiny", ["model.decoder_layers=1"]))
    assert any("image_attn" in k for k in model.state_dict()) and not any("image_attn" in k for k in plain.state_dict())
