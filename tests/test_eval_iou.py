"""Rotated 3D IoU: hand values, degenerate cases, invariances, and the shapely reference."""

import math

import numpy as np
import pytest

from m3d2.eval.iou import bev_iou, box_iou_3d, paired_box_iou_3d
from m3d2.eval.reference import bev_iou_reference, box_iou_3d_reference


def box(cx=0.0, cy=0.0, cz=0.0, dx=1.0, dy=1.0, dz=1.0, yaw=0.0):
    return np.array([[cx, cy, cz, dx, dy, dz, yaw]], dtype=np.float64)


def iou(a, b):
    return float(box_iou_3d(a, b)[0, 0])


def test_identical_boxes():
    assert iou(box(), box()) == pytest.approx(1.0, abs=1e-12)
    b = box(1.3, -2.1, 0.4, 2.0, 0.5, 0.9, 0.7)
    assert iou(b, b) == pytest.approx(1.0, abs=1e-12)


def test_disjoint_boxes():
    assert iou(box(), box(cx=3.0)) == 0.0
    assert iou(box(), box(cz=3.0)) == 0.0
    assert iou(box(yaw=0.3), box(cx=2.0, cy=2.0, yaw=1.1)) == 0.0


def test_touching_boxes():
    assert iou(box(), box(cx=1.0)) == 0.0  # shared face x = 0.5
    assert iou(box(), box(cz=1.0)) == 0.0  # stacked
    assert iou(box(), box(cx=1.0, cy=1.0)) == 0.0  # shared edge only
    # rotated boxes sharing a face: c + (1, 0) rotated by yaw
    yaw = 0.4
    assert iou(box(yaw=yaw), box(math.cos(yaw), math.sin(yaw), yaw=yaw)) == pytest.approx(0.0, abs=1e-12)


def test_box_inside_another_is_the_volume_ratio():
    inner = box(0.2, -0.1, 0.05, 0.5, 0.4, 0.3, 0.3)
    outer = box(0.0, 0.0, 0.0, 2.0, 2.0, 1.0, 0.0)
    assert iou(inner, outer) == pytest.approx(0.5 * 0.4 * 0.3 / 4.0, rel=1e-12)


def test_rotated_45_degrees_hand_value():
    # The unit square and the same square turned by 45 degrees meet in a regular octagon of area 2(sqrt2 - 1).
    octagon = 2 * (math.sqrt(2) - 1)
    assert iou(box(), box(yaw=math.pi / 4)) == pytest.approx(octagon / (2 - octagon), rel=1e-12)
    assert iou(box(), box(yaw=math.pi / 4)) == pytest.approx(math.sqrt(2) / 2, rel=1e-12)
    # half the height overlaps: intersection halves, union grows
    inter = octagon * 0.5
    assert iou(box(), box(cz=0.5, yaw=math.pi / 4)) == pytest.approx(inter / (2 - inter), rel=1e-12)


def test_parallel_edges():
    # Same orientation, shifted by half a length along the box's own x axis: overlap 1/2, IoU 1/3.
    yaw = 0.6
    shifted = box(0.5 * 2 * math.cos(yaw), 0.5 * 2 * math.sin(yaw), 0, 2.0, 1.0, 1.0, yaw)
    assert iou(box(dx=2.0, yaw=yaw), shifted) == pytest.approx(1 / 3, rel=1e-12)
    # collinear edges on both sides: a thinner box centred in a wider one
    assert iou(box(dx=2.0), box(dx=1.0)) == pytest.approx(0.5, rel=1e-12)


def test_tiny_boxes():
    s = 1e-3
    a = box(4.2, -3.1, 0.7, s, s, s, 0.0)
    b = box(4.2, -3.1, 0.7, s, s, s, math.pi / 4)
    assert iou(a, b) == pytest.approx(math.sqrt(2) / 2, rel=1e-9)
    assert iou(a, a) == pytest.approx(1.0, rel=1e-9)
    c = box(4.2 + s / 2, -3.1, 0.7, s, s, s, 0.0)
    assert iou(a, c) == pytest.approx(1 / 3, rel=1e-9)


def test_threshold_values_are_exact():
    # the algo tests rely on these being exact in floating point
    assert iou(box(), box(cx=0.5, dx=2.0)) == 0.5
    assert iou(box(), box(cx=1.5, dx=4.0)) == 0.25


def random_boxes(rng, n):
    return np.c_[rng.uniform(-1, 1, (n, 3)), rng.uniform(0.1, 1.5, (n, 3)), rng.uniform(-4, 4, n)]


def test_symmetric_under_swapping():
    rng = np.random.default_rng(0)
    a, b = random_boxes(rng, 40), random_boxes(rng, 30)
    np.testing.assert_allclose(box_iou_3d(a, b), box_iou_3d(b, a).T, atol=1e-12)
    np.testing.assert_allclose(bev_iou(a, b), bev_iou(b, a).T, atol=1e-12)


def test_invariant_under_half_turn_and_axis_swap():
    rng = np.random.default_rng(1)
    a, b = random_boxes(rng, 30), random_boxes(rng, 30)
    ref = box_iou_3d(a, b)
    turned = a.copy()
    turned[:, 6] += math.pi
    np.testing.assert_allclose(box_iou_3d(turned, b), ref, atol=1e-12)
    swapped = a.copy()
    swapped[:, [3, 4]] = a[:, [4, 3]]
    swapped[:, 6] += math.pi / 2
    np.testing.assert_allclose(box_iou_3d(swapped, b), ref, atol=1e-12)


def test_shapes_and_empty_inputs():
    assert box_iou_3d(np.zeros((0, 7)), box()).shape == (0, 1)
    assert box_iou_3d(box(), np.zeros((0, 7))).shape == (1, 0)
    assert paired_box_iou_3d(np.zeros((0, 7)), np.zeros((0, 7))).shape == (0,)
    with pytest.raises(ValueError):
        box_iou_3d(np.zeros((2, 6)), box())


def test_agrees_with_shapely_reference():
    rng = np.random.default_rng(2)
    a, b = random_boxes(rng, 60), random_boxes(rng, 50)
    # degenerate-prone extras: shared yaws, shared centres, axis-aligned and 90-degree pairs
    extra = np.c_[np.zeros((6, 3)), np.ones((6, 3)), [0, math.pi / 2, math.pi, 0.3, 0.3, -math.pi / 4]]
    a, b = np.r_[a, extra], np.r_[b, extra]
    np.testing.assert_allclose(box_iou_3d(a, b), box_iou_3d_reference(a, b), atol=1e-9, rtol=0)
    np.testing.assert_allclose(bev_iou(a, b), bev_iou_reference(a, b), atol=1e-9, rtol=0)
    assert (box_iou_3d(a, b) > 0).mean() > 0.2  # the scene really overlaps


def test_bev_corners_follow_the_geometry_convention():
    from m3d2.eval.iou import bev_corners
    from m3d2.geometry import box_corners

    b = random_boxes(np.random.default_rng(5), 20)
    np.testing.assert_allclose(bev_corners(b), box_corners(b)[:, :4, :2], atol=1e-12)
    np.testing.assert_allclose(bev_corners(b, centred=True), box_corners(b)[:, :4, :2] - b[:, None, :2], atol=1e-12)


def test_matrix_is_the_same_in_row_blocks():
    from m3d2.eval.iou import _all_pairs

    rng = np.random.default_rng(6)
    a, b = random_boxes(rng, 23), random_boxes(rng, 9)
    np.testing.assert_array_equal(_all_pairs(paired_box_iou_3d, a, b, max_pairs=20), box_iou_3d(a, b))
