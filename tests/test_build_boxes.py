"""PCA boxes: hand-made point sets, invariances, skip reasons, and agreement with the generator's true boxes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from m3d2.annotations import class_by_name
from m3d2.builder.boxes import ISOTROPY, min_area_yaw, object_boxes, pca_box, surface_covariance
from m3d2.eval.iou import paired_box_iou_3d
from m3d2.geometry import box_corners, canonical_boxes, wrap_half_pi
from m3d2.io.house import read_house
from m3d2.io.layout import WorldPaths
from m3d2.io.ply import read_house_ply

# Classes whose generated objects are box-like (one rectangular footprint).
BOX_LIKE = ("cabinet", "chest_of_drawers", "bed", "sofa", "table", "shelving", "appliances", "tv_monitor",
            "picture", "window", "door")


def box_mesh(box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corners (8, 3) and the 12 triangles (12, 3, 3) of a box surface."""
    c = box_corners(box[None])[0]
    quads = ((0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7))
    tris = [c[[q[0], q[1], q[2]]] for q in quads] + [c[[q[0], q[2], q[3]]] for q in quads]
    return c, np.array(tris)


def test_pca_box_recovers_a_rotated_box_exactly():
    truth = np.array([1.0, -2.0, 0.5, 2.0, 0.6, 1.0, 0.7])
    corners, tris = box_mesh(truth)
    for triangles in (None, tris):
        got = pca_box(corners, triangles)
        np.testing.assert_allclose(got, truth, atol=1e-9)


def test_pca_box_is_canonical_and_invariant_to_order_and_translation():
    rng = np.random.default_rng(3)
    truth = canonical_boxes(np.array([0.0, 0.0, 0.0, 0.5, 1.8, 0.9, 2.5]))[0]  # dx < dy given: canonical swaps
    corners, tris = box_mesh(truth)
    pts = np.concatenate([corners, corners.mean(0) + rng.uniform(-0.2, 0.2, (50, 3))])
    a = pca_box(pts, tris)
    b = pca_box(pts[rng.permutation(len(pts))], tris[rng.permutation(len(tris))])
    shift = np.array([10.0, -3.0, 2.0])
    c = pca_box(pts + shift, tris + shift)
    np.testing.assert_allclose(a, b, atol=1e-9)
    np.testing.assert_allclose(c[:3], a[:3] + shift, atol=1e-9)
    np.testing.assert_allclose(c[3:], a[3:], atol=1e-9)
    assert a[3] >= a[4] and -np.pi / 2 <= a[6] < np.pi / 2
    np.testing.assert_allclose(a, truth, atol=1e-9)  # the interior points do not change the tight ranges


def test_area_weighting_ignores_a_small_part_with_many_vertices():
    """A 2 x 1 m slab plus a 2 cm handle near one corner: vertex PCA is tilted by the handle's 8 vertices
    (they weigh as much as the whole slab's), the surface PCA is not."""
    body = np.array([0.0, 0.0, 0.5, 2.0, 1.0, 1.0, 0.0])
    handle = np.array([0.9, 0.52, 0.9, 0.02, 0.04, 0.02, 0.0])
    cb, tb = box_mesh(body)
    ch, th = box_mesh(handle)
    pts, tris = np.concatenate([cb, ch]), np.concatenate([tb, th])
    surface = pca_box(pts, tris)
    assert abs(surface[6]) < np.deg2rad(0.5)
    vertex_cov = np.cov(pts[:, :2].T, bias=True)
    vals, vecs = np.linalg.eigh(vertex_cov)
    tilt = abs(wrap_half_pi(np.arctan2(vecs[1, 1], vecs[0, 1])))
    assert tilt > np.deg2rad(2), "the example must actually tilt plain vertex PCA"


def test_surface_covariance_matches_monte_carlo():
    rng = np.random.default_rng(0)
    _, tris = box_mesh(np.array([0.3, 0.1, 0.0, 1.5, 0.7, 0.4, 0.4]))
    area = np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1) / 2
    k = rng.choice(len(tris), size=400_000, p=area / area.sum())
    u = rng.random((len(k), 2))
    flip = u.sum(1) > 1
    u[flip] = 1 - u[flip]
    t = tris[k]
    pts = t[:, 0] + u[:, :1] * (t[:, 1] - t[:, 0]) + u[:, 1:] * (t[:, 2] - t[:, 0])
    np.testing.assert_allclose(surface_covariance(tris), np.cov(pts[:, :2].T, bias=True), atol=2e-3)


def test_square_footprint_uses_the_minimum_area_rectangle():
    truth = np.array([0.0, 0.0, 0.9, 0.7, 0.68, 1.8, 0.9])
    corners, tris = box_mesh(truth)
    cov = surface_covariance(tris)
    vals = np.linalg.eigvalsh(cov)
    assert vals[0] > ISOTROPY * vals[1]  # nearly isotropic: PCA alone is unreliable here
    np.testing.assert_allclose(pca_box(corners, tris), truth, atol=1e-9)
    assert min_area_yaw(np.zeros((4, 2))) is None  # no area: no rectangle


def _house_and_mesh(world):
    paths = WorldPaths(world)
    scan = sorted(p.name for p in paths.scans_root.iterdir())[0]
    sp = paths.scan(scan)
    return read_house(sp.house), read_house_ply(sp.ply)


def test_skip_reasons_are_counted(build_world):
    house, mesh = _house_and_mesh(build_world)
    base = object_boxes(house, mesh)
    targets = len(base) + sum(base.skipped.values())
    victims = base.object_ids[:3]
    seg = mesh.segment_id.copy()
    faces = mesh.faces.copy()
    seg[seg == victims[0]] = -1  # no faces left
    first = np.flatnonzero(seg == victims[1])
    seg[first[1:]] = -1  # one triangle: 3 vertices
    flat = np.unique(faces[seg == victims[2]])
    vertices = mesh.vertices.copy()
    vertices[flat, 2] = vertices[flat[0], 2]  # flattened: zero height
    edited = dataclasses.replace(mesh, segment_id=seg, faces=faces, vertices=vertices)
    got = object_boxes(house, edited)
    assert got.skipped.get("no_faces", 0) == base.skipped.get("no_faces", 0) + 1
    assert got.skipped.get("too_few_vertices", 0) == 1
    assert got.skipped.get("degenerate", 0) == 1
    assert len(got) + sum(got.skipped.values()) == targets
    assert set(got.object_ids) == set(base.object_ids) - set(victims.tolist())
    assert {"wall", "floor", "ceiling"} <= set(got.non_target)


def test_house_source_is_the_o_line_box(build_world):
    house, mesh = _house_and_mesh(build_world)
    got = object_boxes(house, mesh, source="house")
    expect = np.array([house.objects[i].box() for i in got.object_ids])
    np.testing.assert_array_equal(got.boxes, expect)
    assert got.object_ids.tolist() == object_boxes(house, mesh).object_ids.tolist()
    with pytest.raises(ValueError):
        object_boxes(house, mesh, source="nope")


def test_pca_boxes_match_the_true_boxes_of_box_like_objects(build_world):
    """The generator's .house O lines are the exact boxes; elongated box-like objects must come out with
    IoU >= 0.9 and yaw within 3 degrees (modulo pi: boxes are symmetric under a half turn)."""
    ious, yaw_err, n_by_class = [], [], {}
    wanted = {class_by_name()[c].class_id for c in BOX_LIKE}
    paths = WorldPaths(build_world)
    for scan in sorted(p.name for p in paths.scans_root.iterdir()):
        sp = paths.scan(scan)
        house, mesh = read_house(sp.house), read_house_ply(sp.ply)
        got = object_boxes(house, mesh)
        truth = np.array([house.objects[i].box() for i in got.object_ids])
        keep = np.isin(got.class_ids, list(wanted)) & (truth[:, 3] > 1.2 * truth[:, 4])
        ious.append(paired_box_iou_3d(got.boxes[keep], truth[keep]))
        yaw_err.append(np.abs(wrap_half_pi(got.boxes[keep, 6] - truth[keep, 6])))
        for c in got.class_ids[keep]:
            n_by_class[int(c)] = n_by_class.get(int(c), 0) + 1
    ious, yaw_err = np.concatenate(ious), np.concatenate(yaw_err)
    print(f"\n{len(ious)} elongated box-like objects of {len(n_by_class)} classes: IoU min {ious.min():.4f} "
          f"mean {ious.mean():.4f}, yaw error max {np.degrees(yaw_err.max()):.3f} deg")
    assert len(ious) >= 30 and len(n_by_class) >= 8
    assert ious.min() >= 0.9
    assert np.degrees(yaw_err.max()) <= 3.0
