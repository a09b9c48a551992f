"""Geometric augmentation (turn about +z, mirror y -> -y) keeps images, cameras and boxes consistent; yaw codes."""

import math

import numpy as np
import pytest
import torch
from test_det_geometry import random_canonical_boxes, random_rig

from bsg.det.augment import GeometricAugment, mirror_viewpoint, rotate_viewpoint
from bsg.det.boxes import decode_boxes, encode_boxes
from bsg.det.config import load_config
from bsg.det.data import build_dataset
from bsg.det.toy import ToyReader
from m3d2.geometry import box_corners, canonical_boxes, project_points, wrap_half_pi

W, H = 80, 64


def projections(K, cam2ego, points):
    """(6, P, 2) pixels and (6, P) depths of ego points in every camera (m3d2.geometry)."""
    uv, z = zip(*(project_points(K[k], cam2ego[k], points) for k in range(len(K))))
    return np.stack(uv), np.stack(z)


def scene(seed=0):
    K, cam2ego = random_rig(seed)
    boxes = random_canonical_boxes(20, seed)
    images = np.random.default_rng(seed).integers(0, 256, (6, H, W, 3), dtype=np.uint8)
    return images, K, cam2ego, boxes


def same_corner_sets(a, b):
    """Each box of ``a`` covers the same corners as the box of ``b`` (canonical form may reorder them)."""
    ca, cb = box_corners(a), box_corners(b)
    d = np.linalg.norm(ca[:, :, None] - cb[:, None], axis=-1)  # (n, 8, 8)
    return np.allclose(d.min(-1), 0, atol=1e-9) and np.allclose(d.min(-2), 0, atol=1e-9)


@pytest.mark.parametrize("angle", [0.3, -2.0, math.pi])
def test_turn_keeps_every_projection(angle):
    _, K, cam2ego, boxes = scene()
    new_cam2ego, new_boxes = rotate_viewpoint(cam2ego, boxes, angle)
    np.testing.assert_allclose(np.linalg.det(new_cam2ego[:, :3, :3]), 1.0)
    assert np.all(new_boxes[:, 3] >= new_boxes[:, 4]) and np.all(np.abs(new_boxes[:, 6] + 1e-12) <= math.pi / 2)
    uv, z = projections(K, cam2ego, boxes[:, :3])
    uv2, z2 = projections(K, new_cam2ego, new_boxes[:, :3])
    np.testing.assert_allclose(uv2, uv, atol=1e-9)  # same pixel in the same (unchanged) image
    np.testing.assert_allclose(z2, z, atol=1e-9)
    rotated = boxes.copy()
    rotated[:, :2] = boxes[:, :2] @ np.array([[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]])
    np.testing.assert_allclose(new_boxes[:, :3], rotated[:, :3], atol=1e-12)
    corners_then = box_corners(boxes).reshape(-1, 3)
    uvc, _ = projections(K, cam2ego, corners_then)
    uvc2, _ = projections(K, new_cam2ego, box_corners(new_boxes).reshape(-1, 3))
    assert same_corner_sets(new_boxes, canonical_boxes(np.column_stack([rotated[:, :6], boxes[:, 6] + angle])))
    assert np.allclose(np.sort(uvc2.reshape(6, -1, 8, 2), axis=2), np.sort(uvc.reshape(6, -1, 8, 2), axis=2))


def test_mirror_moves_each_projection_to_the_mirrored_pixel():
    images, K, cam2ego, boxes = scene(1)
    im2, K2, cam2ego2, boxes2 = mirror_viewpoint(images, K, cam2ego, boxes)
    R2 = cam2ego2[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(R2), 1.0)  # still a proper rigid transform
    np.testing.assert_allclose(R2 @ R2.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (6, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(K2[:, 0, 2], W - K[:, 0, 2])  # cx -> W - cx
    np.testing.assert_allclose(K2[:, 1], K[:, 1])
    np.testing.assert_array_equal(im2[:, :, ::-1], images)  # flipped left-right
    uv, z = projections(K, cam2ego, boxes[:, :3])
    uv2, z2 = projections(K2, cam2ego2, boxes2[:, :3])
    np.testing.assert_allclose(uv2[..., 0], W - uv[..., 0], atol=1e-9)
    np.testing.assert_allclose(uv2[..., 1], uv[..., 1], atol=1e-9)
    np.testing.assert_allclose(z2, z, atol=1e-9)
    mirrored = np.column_stack([boxes[:, 0], -boxes[:, 1], boxes[:, 2:6], -boxes[:, 6]])
    assert same_corner_sets(boxes2, canonical_boxes(mirrored))
    # the corners of the mirrored box are the mirrored corners: y -> -y
    flipped = box_corners(boxes) * np.array([1.0, -1.0, 1.0])
    assert same_corner_sets(boxes2, boxes2) and np.allclose(
        np.sort(box_corners(boxes2).reshape(-1, 8, 3)[..., 1], -1), np.sort(flipped[..., 1], -1)
    )
    back = mirror_viewpoint(im2, K2, cam2ego2, boxes2)  # mirroring twice is the identity
    np.testing.assert_array_equal(back[0], images)
    np.testing.assert_allclose(back[1], K, atol=1e-12)
    np.testing.assert_allclose(back[2], cam2ego, atol=1e-12)
    np.testing.assert_allclose(back[3], boxes, atol=1e-12)


def test_a_pixel_keeps_its_ray_under_the_mirror():
    """Pixel (u, v) of image k and pixel (W - u, v) of the flipped image see the mirrored 3D point."""
    images, K, cam2ego, _ = scene(2)
    _, K2, cam2ego2, _ = mirror_viewpoint(images, K, cam2ego, np.zeros((0, 7)))
    pts = np.random.default_rng(2).uniform(-4, 4, (50, 3))
    uv, z = projections(K, cam2ego, pts)
    uv2, z2 = projections(K2, cam2ego2, pts * [1, -1, 1])
    np.testing.assert_allclose(uv2[..., 0], W - uv[..., 0], atol=1e-9)
    np.testing.assert_allclose(uv2[..., 1], uv[..., 1], atol=1e-9)


def test_augment_draws_from_seed_epoch_and_index():
    images, K, cam2ego, boxes = scene(3)
    aug = GeometricAugment(max_rotation=180.0, mirror_prob=0.5, seed=7)
    a = aug(images, K, cam2ego, boxes, epoch=2, index=5)
    b = aug(images, K, cam2ego, boxes, epoch=2, index=5)
    c = aug(images, K, cam2ego, boxes, epoch=3, index=5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.allclose(a[2], c[2])
    off = GeometricAugment()
    assert not off.active and all(np.array_equal(x, y) for x, y in zip(off(images, K, cam2ego, boxes, 0, 0), scene(3)))
    draws = [aug(images, K, cam2ego, boxes, 0, i)[1][:, 0, 2] for i in range(200)]
    mirrored = np.mean([not np.allclose(d, K[:, 0, 2]) for d in draws])
    assert 0.35 < mirrored < 0.65


def test_training_dataset_augments_and_refilters_the_range():
    """Every augmented target projects where an original box projects (mirrored when the images are), and
    targets are filtered to the BEV range after the turn."""
    reader = ToyReader({"train": 3, "val_unseen": 3}, image_size=(48, 64), max_boxes=4)
    cfg = load_config("det_tiny", ["data.max_rotation=180", "data.mirror_prob=0.5", "model.x_range=[-3, 3]"])
    train, plain = build_dataset(cfg, reader, reader.keys("train"), train=True), build_dataset(cfg, reader, [])
    assert plain.augment is None and train.augment.active
    mirrors = 0
    for epoch in range(4):
        train.set_epoch(epoch)
        for i in range(len(train)):
            it, s = train[i], reader.sample(*reader.keys("train")[i])
            images = it["images"].numpy().transpose(0, 2, 3, 1)
            mirrored = not np.array_equal(images, s.images)
            assert not mirrored or np.array_equal(images[:, :, ::-1], s.images)
            mirrors += mirrored
            boxes = it["boxes"].double().numpy()
            assert np.all(np.abs(boxes[:, 0]) < 3)
            uv, z = projections(s.K, s.cam2ego, s.boxes[:, :3])  # (6, n, 2) originals
            uv2, z2 = projections(it["K"].double().numpy(), it["cam2ego"].double().numpy(), boxes[:, :3])
            if mirrored:
                uv2[..., 0] = 64 - uv2[..., 0]
            for j in range(len(boxes)):  # the box it came from: same depth and pixel in all six cameras
                err = np.abs(uv2[:, j, None] - uv).max(axis=(0, 2)) + np.abs(z2[:, j, None] - z).max(axis=0)
                assert err.min() < 1e-3
            torch.testing.assert_close(it["codes"], encode_boxes(it["boxes"], cfg.model.yaw_code))
    assert 0 < mirrors < 12


@pytest.mark.parametrize("yaw_code", ["sincos", "sincos2"])
def test_yaw_codes_round_trip_canonical_boxes(yaw_code):
    b = random_canonical_boxes(300, seed=4)
    b[:4, 6] = [-math.pi / 2, -math.pi / 2 + 1e-9, math.pi / 2 - 1e-9, 0.0]  # at and next to the jump
    codes = encode_boxes(torch.from_numpy(b), yaw_code)
    decoded = decode_boxes(codes, yaw_code).numpy()
    np.testing.assert_allclose(decoded[:, :6], b[:, :6], atol=1e-12)
    np.testing.assert_allclose(wrap_half_pi(decoded[:, 6] - b[:, 6]), 0.0, atol=1e-9)  # the same box
    np.testing.assert_allclose(canonical_boxes(decoded)[4:], b[4:], atol=1e-12)


def test_doubled_yaw_code_is_continuous_across_the_half_turn():
    """Boxes at yaw -pi/2 and pi/2 - e are the same box up to e: sincos2 codes agree, sincos codes jump."""
    box = torch.tensor(
        [[1.0, 2.0, 0.0, 2.0, 1.0, 1.0, -math.pi / 2], [1.0, 2.0, 0.0, 2.0, 1.0, 1.0, math.pi / 2 - 1e-3]],
        dtype=torch.float64,
    )
    twice, once = encode_boxes(box, "sincos2"), encode_boxes(box, "sincos")
    assert (twice[0] - twice[1]).abs().sum() < 3e-3
    assert (once[0] - once[1]).abs().sum() > 1.9
    np.testing.assert_allclose(twice[0, 6:].numpy(), [0.0, -1.0], atol=1e-12)  # hand value: 2 yaw = -pi


def test_quarter_turn_code_round_trips_to_the_same_boxes():
    """sincos4 writes each box with its yaw in [-pi/4, pi/4) (extents swapped on an odd quarter turn): decoding gives
    a box of that form covering the same points, i.e. the same canonical box."""
    b = random_canonical_boxes(300, seed=5)
    b[:5, 6] = [-math.pi / 2, -math.pi / 4, -math.pi / 4 + 1e-9, math.pi / 4 - 1e-9, math.pi / 4]  # at the cuts
    decoded = decode_boxes(encode_boxes(torch.from_numpy(b), "sincos4"), "sincos4").numpy()
    assert np.all(np.abs(decoded[:, 6]) <= math.pi / 4 + 1e-9)
    assert (decoded[:, 3] < decoded[:, 4]).sum() > 50  # the extents are no longer dx >= dy
    back = canonical_boxes(decoded)
    np.testing.assert_allclose(back[:, :6], b[:, :6], atol=1e-12)
    np.testing.assert_allclose(wrap_half_pi(back[:, 6] - b[:, 6] + 1e-6) - 1e-6, 0.0, atol=1e-9)


def test_quarter_turn_code_gives_the_boxes_of_a_room_one_angle():
    """A room turned by 0.3 rad, a box along its wall and one across it: sincos4 gives both the angle code of 0.3
    (hand values sin 1.2, cos 1.2) and moves the difference into the extents; sincos2 gives them opposite codes."""
    box = torch.tensor(
        canonical_boxes([[1.0, 2.0, 0.0, 2.0, 1.0, 0.5, 0.3], [3.0, 0.0, 0.0, 2.0, 1.0, 0.5, 0.3 + math.pi / 2]]),
        dtype=torch.float64,
    )
    four, two = encode_boxes(box, "sincos4"), encode_boxes(box, "sincos2")
    np.testing.assert_allclose(four[:, 6:].numpy(), [[math.sin(1.2), math.cos(1.2)]] * 2, atol=1e-12)
    np.testing.assert_allclose(four[:, 3:5].exp().numpy(), [[2.0, 1.0], [1.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(two[0, 6:].numpy(), [math.sin(0.6), math.cos(0.6)], atol=1e-12)
    np.testing.assert_allclose(two[1, 6:].numpy(), -two[0, 6:].numpy(), atol=1e-12)
