"""Test-time augmentation: each pass is the training augmentation, detections map back exactly, the fusion rule."""

import math

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from test_det_augment import same_corner_sets, scene
from torch import nn
from torch.utils.data import DataLoader

from bsg.cli import main as bsg_main
from bsg.det.augment import mirror_viewpoint, rotate_viewpoint
from bsg.det.boxes import encode_boxes
from bsg.det.config import load_config, to_dict
from bsg.det.data import DetectionDataset, collate
from bsg.det.model import build_model
from bsg.det.postprocess import Detections
from bsg.det.predict import predict
from bsg.det.toy import ToyReader
from bsg.det.tta import TestTimeAugment, fuse, to_ego, transform_batch
from bsg.runtime.checkpoint import save_checkpoint
from m3d2.errors import InputError
from m3d2.geometry import box_corners, canonical_boxes

TURN_AND_MIRROR = [(0.0, True), (math.pi / 2, False), (-2.0, True), (math.pi, False)]


def test_passes_are_equal_turns_each_mirrored_on_request():
    assert TestTimeAugment().passes() == [(0.0, False)] and not TestTimeAugment().active
    assert TestTimeAugment(4).passes() == [(k * math.pi / 2, False) for k in range(4)]
    assert TestTimeAugment(2, mirror=True).passes() == [(0.0, False), (0.0, True), (math.pi, False), (math.pi, True)]
    assert TestTimeAugment(1, mirror=True).active and TestTimeAugment().radius == 0.5  # m3d2 eval's TP distance
    tags = [TestTimeAugment(*a).tag for a in ((1,), (8,), (8, True), (4, False, 0.3))]
    assert tags == ["", "tta8", "tta8m", "tta4-r0.3"]
    for bad, match in (({"turns": 0}, "--tta-turns 0: expected a whole number >= 1"), ({"radius": 0.0}, "> 0")):
        with pytest.raises(InputError, match=match):
            TestTimeAugment(**bad)


@pytest.mark.parametrize("angle, mirror", TURN_AND_MIRROR)
def test_a_pass_sees_the_viewpoint_as_the_training_augmentation_makes_it(angle, mirror):
    images, K, cam2ego, boxes = scene()
    new_cam2ego, _ = rotate_viewpoint(cam2ego, boxes, angle)
    new_images, new_K = images, K
    if mirror:
        new_images, new_K, new_cam2ego, _ = mirror_viewpoint(images, K, new_cam2ego, boxes)
    batch = torch.from_numpy(images.transpose(0, 3, 1, 2)[None].copy())  # (1, 6, 3, H, W) as collated
    got_images, got_K, got_cam2ego = transform_batch(batch, torch.from_numpy(K)[None], torch.from_numpy(cam2ego)[None],
                                                     angle, mirror)  # fmt: skip
    assert torch.equal(got_images[0], torch.from_numpy(new_images.transpose(0, 3, 1, 2).copy()))
    np.testing.assert_allclose(got_K[0].numpy(), new_K, atol=1e-12)
    np.testing.assert_allclose(got_cam2ego[0].numpy(), new_cam2ego, atol=1e-12)


@pytest.mark.parametrize("angle, mirror", TURN_AND_MIRROR)
def test_detections_of_a_pass_map_back_to_the_viewpoints_frame(angle, mirror):
    images, K, cam2ego, boxes = scene()
    _, seen = rotate_viewpoint(cam2ego, boxes, angle)  # the boxes as the pass sees them
    if mirror:
        seen = mirror_viewpoint(images, K, cam2ego, seen)[3]
    scores, labels = np.linspace(1, 0.1, len(boxes)), np.arange(len(boxes)) % 17
    back = to_ego(Detections(scores, labels, seen), angle, mirror)
    assert same_corner_sets(back.boxes, boxes) and back.scores is scores and back.labels is labels


def test_fusion_joins_a_class_within_the_radius_and_scores_by_the_passes_that_found_it():
    def box(x, y, dx=1.0):
        return [x, y, 0.5, dx, 0.5, 0.8, 0.1]

    a = Detections(np.array([0.8, 0.6]), np.array([2, 2]), canonical_boxes(np.array([box(1, 0), box(3, 3)])))
    seen = canonical_boxes(np.array([box(1, 0), box(1.2, 0, 2.0), box(1.05, 0)]))
    b = Detections(np.array([0.9, 0.4, 0.2]), np.array([5, 2, 2]), seen)  # a class-5 box, the chair twice
    fused = fuse([a, b], radius=0.5, topk=10)
    np.testing.assert_allclose(fused.scores, [(0.8 + 0.4) / 2, 0.9 / 2, 0.6 / 2])  # a pass counts its best once
    assert fused.labels.tolist() == [2, 5, 2]
    w = np.array([0.8, 0.4, 0.2])
    np.testing.assert_allclose(fused.boxes[0, 0], (w * [1, 1.2, 1.05]).sum() / w.sum())  # score-weighted centre
    np.testing.assert_allclose(fused.boxes[0, 3], np.exp((w * np.log([1, 2, 1])).sum() / w.sum()))  # geometric size
    np.testing.assert_allclose(fused.boxes[0, 6], 0.1)  # the yaw of its best box
    np.testing.assert_allclose(fused.boxes[1], box(1, 0))
    assert len(fuse([a, b], radius=0.5, topk=2).scores) == 2
    apart = fuse([a, b], radius=0.15, topk=10)  # 1.2 is 0.2 m from the chair: its own cluster; 1.05 joins the chair
    assert sorted(np.round(apart.boxes[apart.labels == 2, 0], 4).tolist()) == [1.01, 1.2, 3.0]
    between = Detections(np.array([0.9, 0.8, 0.7]), np.array([1, 1, 1]), canonical_boxes(np.array(
        [box(0, 0), box(1, 0), box(0.6, 0)])))  # fmt: skip
    near = fuse([between], radius=0.7, topk=10)  # 0.6 is within both first boxes' radius: it joins the nearer one
    np.testing.assert_allclose(near.boxes[near.scores == 0.8, 0], (0.8 * 1 + 0.7 * 0.6) / 1.5)


class AxisModel(nn.Module):
    """A detector that sees the rig, not the images: one box 2 m along camera 0's optical axis, turned with it."""

    yaw_code = "sincos2"

    def forward(self, K, cam2ego, images=None):
        axis = cam2ego[:, 0, :3, 2].double()
        centre = cam2ego[:, 0, :3, 3].double() + 2 * axis
        yaw = torch.atan2(axis[:, 1], axis[:, 0])
        size = torch.tensor([1.0, 0.4, 0.8], dtype=torch.float64).expand(len(yaw), 3)
        boxes = torch.cat([centre, size, yaw[:, None]], -1)
        codes = encode_boxes(boxes, self.yaw_code).float()[None, :, None]  # (L=1, B, Q=1, 8)
        logits = torch.full((1, len(yaw), 1, 17), -9.0)
        logits[..., 3] = 1.5
        return {"logits": logits, "codes": codes}


def test_every_pass_of_an_equivariant_detector_agrees_with_the_plain_prediction():
    reader = ToyReader({"val_unseen": 3}, image_size=(48, 64))
    cfg = load_config("det_tiny")
    ds = DetectionDataset(reader, reader.keys(split="val_unseen"), cfg.data.image_size, AxisModel.yaw_code)
    loader = DataLoader(ds, 2, collate_fn=collate)
    plain = predict(AxisModel(), loader, torch.device("cpu"), 3, AxisModel.yaw_code, progress=False)
    off = predict(AxisModel(), loader, torch.device("cpu"), 3, AxisModel.yaw_code, False, TestTimeAugment())
    assert all(np.array_equal(p[1].boxes, o[1].boxes) and p[0] == o[0] for p, o in zip(plain, off))  # 1 pass: as is
    tta = TestTimeAugment(turns=4, mirror=True)
    fused = predict(AxisModel(), loader, torch.device("cpu"), 3, AxisModel.yaw_code, False, tta)
    for (key, p), (key2, f) in zip(plain, fused):
        assert key == key2 and f.labels[0] == p.labels[0] == 3
        np.testing.assert_allclose(f.scores[0], p.scores[0], rtol=1e-6)  # found by all 8 passes
        corners = np.linalg.norm(box_corners(f.boxes[:1])[0][:, None] - box_corners(p.boxes[:1])[0][None], axis=-1)
        assert corners.min(1).max() < 1e-4  # the same box (float32 codes), whichever corner the canonical form names


def test_cli_predicts_with_test_time_augmentation_and_rejects_it_without_a_detector(built, tmp_path, capsys):
    torch.manual_seed(0)
    cfg = load_config("det_tiny")
    ckpt = tmp_path / "best.pt"
    save_checkpoint(ckpt, kind="det", config=to_dict(cfg), model=build_model(cfg).state_dict())
    out = tmp_path / "p.parquet"
    common = ["predict", "--shards", str(built), "--split", "val_unseen", "--workers", "0", "--no-progress"]
    assert bsg_main([*common, "--ckpt", str(ckpt), "-o", str(out), "--tta-turns", "2", "--tta-mirror"]) == 0
    assert "(4 test-time passes (2 turns, each mirrored), fused within 0.5 m) to" in capsys.readouterr().out
    table = pq.read_table(out)
    assert table.num_rows > 0 and 0 <= min(table["score"].to_pylist()) <= max(table["score"].to_pylist()) <= 1
    cases = [
        (["--prior", "--tta-turns", "4"], "--tta-turns / --tta-mirror: only with --ckpt"),
        (["--ckpt", str(ckpt), "--tta-turns", "0"], "--tta-turns 0: expected a whole number >= 1"),
        (["--ckpt", str(ckpt), "--tta-radius", "-1"], "--tta-radius -1.0: expected a distance > 0"),
    ]
    for extra, expected in cases:
        assert bsg_main([*common, *extra, "-o", str(tmp_path / "q.parquet")]) == 2
        err = capsys.readouterr().err
        assert expected in err and err.count("\n") == 1, err
    assert not (tmp_path / "q.parquet").exists()
