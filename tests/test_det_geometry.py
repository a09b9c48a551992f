"""Box encodings, the BEV grid and the projection of reference points (against m3d2.geometry)."""

import numpy as np
import torch

from bsg.det.boxes import axis_aligned, decode_boxes, encode_boxes
from bsg.det.projection import bev_cell_centres, height_anchors, project_to_cameras, reference_points
from bsg.det.toy import horizontal_rig
from m3d2.geometry import box_corners, canonical_boxes, project_points, rotation_z


def random_canonical_boxes(n, seed=0):
    rng = np.random.default_rng(seed)
    b = np.column_stack([rng.uniform(-5, 5, (n, 3)), rng.uniform(0.05, 3, (n, 3)), rng.uniform(-4, 4, n)])
    return canonical_boxes(b)


def test_decode_encode_round_trip_on_canonical_boxes():
    b = random_canonical_boxes(200)
    codes = encode_boxes(torch.from_numpy(b), "sincos")
    assert codes.shape == (200, 8)
    np.testing.assert_allclose(decode_boxes(codes, "sincos").numpy(), b, atol=1e-12)
    # hand value: yaw 0 box of size 1 x 0.5 x 2
    c = encode_boxes(torch.tensor([[1.0, 2.0, 3.0, 1.0, 0.5, 2.0, 0.0]], dtype=torch.float64), "sincos")
    np.testing.assert_allclose(c[0].numpy(), [1, 2, 3, 0, np.log(0.5), np.log(2), 0, 1])


def test_axis_aligned_box_encloses_the_oriented_one():
    b = random_canonical_boxes(50, seed=1)
    a = axis_aligned(b)
    assert np.all(a[:, 6] == 0)
    corners = box_corners(b)
    lo, hi = a[:, None, :3] - a[:, None, 3:6] / 2, a[:, None, :3] + a[:, None, 3:6] / 2
    assert np.all(corners >= lo - 1e-9) and np.all(corners <= hi + 1e-9)
    assert np.allclose(corners.min(1), lo[:, 0]) and np.allclose(corners.max(1), hi[:, 0])  # tight


def test_bev_grid_and_anchors_hand_values():
    c = bev_cell_centres(11, 11, (-5.0, 5.0), (-5.0, 5.0))
    assert c.shape == (121, 2)
    np.testing.assert_allclose(c[0].numpy(), [-5 + 5 / 11, -5 + 5 / 11], rtol=1e-6)
    np.testing.assert_allclose(c[1, 0] - c[0, 0], 10 / 11, rtol=1e-6)  # row-major: x varies fastest
    np.testing.assert_allclose(c[60].numpy(), [0, 0], atol=1e-6)
    np.testing.assert_allclose(height_anchors(4, (-1.0, 2.0)).numpy(), [-0.625, 0.125, 0.875, 1.625], rtol=1e-6)
    assert reference_points(c, height_anchors(4, (-1.0, 2.0))).shape == (121, 4, 3)


def random_rig(seed=0):
    """Six cameras with random intrinsics and poses (rotation about z and a tilt, translation off-centre)."""
    rng = np.random.default_rng(seed)
    K = np.zeros((6, 3, 3))
    cam2ego = np.zeros((6, 4, 4))
    _, base = horizontal_rig(80, 64)
    for k in range(6):
        f = rng.uniform(40, 80)
        K[k] = [[f, 0, rng.uniform(30, 50)], [0, f * rng.uniform(0.9, 1.1), rng.uniform(25, 40)], [0, 0, 1]]
        tilt = np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
        cam2ego[k, :3, :3] = rotation_z(rng.uniform(-0.3, 0.3)) @ base[k, :3, :3] @ tilt
        cam2ego[k, :3, 3] = rng.uniform(-0.2, 0.2, 3)
        cam2ego[k, 3, 3] = 1
    return K, cam2ego


def test_projection_agrees_with_m3d2_geometry():
    K, cam2ego = random_rig()
    pts = np.random.default_rng(3).uniform(-5, 5, (300, 3))
    uv, valid = project_to_cameras(
        torch.from_numpy(pts), torch.from_numpy(K)[None], torch.from_numpy(cam2ego)[None], (64, 80), eps=1e-5
    )
    for k in range(6):
        ref_uv, depth = project_points(K[k], cam2ego[k], pts)
        ok = depth > 1e-5
        np.testing.assert_allclose(uv[0, k, ok].numpy() * [80, 64], ref_uv[ok], rtol=1e-9, atol=1e-7)
        inside = ok & (ref_uv[:, 0] >= 0) & (ref_uv[:, 0] < 80) & (ref_uv[:, 1] >= 0) & (ref_uv[:, 1] < 64)
        np.testing.assert_array_equal(valid[0, k].numpy(), inside)


def test_box_centre_lands_where_the_builder_sees_it():
    """A box centre in front of camera 2 of the rig projects to the pixel m3d2.geometry gives, in camera 2 only."""
    K, cam2ego = horizontal_rig(80, 64)
    centre = np.array([[3.0 * np.cos(np.deg2rad(120)), 3.0 * np.sin(np.deg2rad(120)), 0.0]])  # straight ahead of cam 2
    uv, valid = project_to_cameras(
        torch.from_numpy(centre), torch.from_numpy(K)[None], torch.from_numpy(cam2ego)[None], (64, 80)
    )
    np.testing.assert_allclose(uv[0, 2, 0].numpy() * [80, 64], [40, 32], atol=1e-9)  # principal point
    np.testing.assert_allclose(uv[0, 2, 0].numpy() * [80, 64], project_points(K[2], cam2ego[2], centre)[0][0])
    assert valid[0, :, 0].tolist() == [False, False, True, False, False, False]


def test_masks_behind_camera_and_outside_image():
    K, cam2ego = horizontal_rig(80, 64)
    K, cam2ego = torch.from_numpy(K)[None], torch.from_numpy(cam2ego)[None]
    pts = torch.tensor(
        [
            [-3.0, 0.0, 0.0],  # behind camera 0 (and it would project inside the image if unmasked)
            [3.0, 0.0, 0.0],  # centre of camera 0
            [3.0, 0.0, 5.0],  # above camera 0's image
            [0.0, 0.0, 0.0],
        ],
        dtype=torch.float64,
    )  # at the optical centre: depth 0
    uv, valid = project_to_cameras(pts, K, cam2ego, (64, 80))
    assert valid[0, 0].tolist() == [False, True, False, False]
    assert not valid[0, :, 3].any()
    assert valid[0, 3, 0]  # camera 3 looks along -x and sees the first point


def test_points_per_viewpoint_project_as_each_viewpoint_alone():
    """(B, P, 3) points (the decoder's reference points, one set per viewpoint) give what projecting each
    viewpoint's own points with its own cameras gives."""
    K, cam2ego = horizontal_rig(80, 64)
    K = torch.from_numpy(K)[None].repeat(2, 1, 1, 1)
    cam2ego = torch.from_numpy(cam2ego)[None].repeat(2, 1, 1, 1)
    cam2ego[1, :, :3, 3] += torch.tensor([0.4, -0.2, 0.1], dtype=cam2ego.dtype)  # another viewpoint's rig
    pts = torch.randn(2, 7, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * 3
    uv, valid = project_to_cameras(pts, K, cam2ego, (64, 80))
    for b in range(2):
        uv_b, valid_b = project_to_cameras(pts[b], K[b : b + 1], cam2ego[b : b + 1], (64, 80))
        torch.testing.assert_close(uv[b], uv_b[0])
        assert torch.equal(valid[b], valid_b[0])
    assert valid.any() and not valid.all()
