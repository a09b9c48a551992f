"""The vectorised renderer and its helpers: the same arrays and bytes as the straightforward formulas."""

from __future__ import annotations

import numpy as np
import pytest

from m3d2.geometry import rotation_z
from m3d2.io.images import ImageWriter, encode_depth, encode_jpeg, read_color, read_depth, write_color, write_depth
from m3d2.synth.layout import generate_layout
from m3d2.synth.render import NUM_WAVES, Renderer, assemble, pixels_by_object
from m3d2.synth.rig import panorama_rig, pixel_directions, sample_intrinsics


def reference_render(renderer: Renderer, K, cam_to_world, width, height):
    """The shading formulas as (N, 3) arrays (the renderer's original code)."""
    d = pixel_directions(K, width, height)
    inv_norm = 1.0 / np.linalg.norm(d, axis=1)
    rays = np.empty((len(d), 6), np.float32)
    rays[:, :3] = cam_to_world[:3, 3]
    rays[:, 3:] = d @ cam_to_world[:3, :3].T.astype(np.float32)
    t, face, normals = renderer.cast(rays)
    miss = face < 0
    face[miss] = 0
    t[miss] = 0.0
    m = renderer.mesh
    obj = m.face_object[face]
    points = rays[:, :3] + rays[:, 3:] * t[:, None]
    R = rotation_z(m.object_yaw)
    k_world = np.einsum("oij,okj->oki", R, m.wave_dirs)
    wave_k = (2 * np.pi * k_world).astype(np.float32)
    wave_phase = (m.wave_phase - 2 * np.pi * np.einsum("okd,od->ok", k_world, m.object_origin)).astype(np.float32)
    phase = np.einsum("nkd,nd->nk", wave_k[obj], points) + wave_phase[obj]
    texture = 1.0 + m.wave_amp.astype(np.float32)[obj] * np.sin(phase).sum(axis=1)
    lambert = np.abs(np.einsum("nd,nd->n", normals, rays[:, 3:])) * inv_norm
    light = (0.35 + 0.65 * lambert) * (0.55 + 0.45 / (1.0 + 0.015 * t * t))
    color = m.part_color[m.face_part].astype(np.float32)[face] * (texture * light)[:, None]
    color[miss] = 0.0
    rgb = np.clip(color * 255.0 + 0.5, 0, 255).astype(np.uint8).reshape(height, width, 3)
    obj = obj.astype(np.int32)
    obj[miss] = -1
    return rgb, t.reshape(height, width), obj.reshape(height, width), points.reshape(height, width, 3)


@pytest.fixture(scope="module")
def house():
    rng = np.random.default_rng(3)
    layout = generate_layout(rng)
    return layout, Renderer(assemble(layout.objects), nthreads=1), rng


@pytest.mark.parametrize("size", [(40, 32), (53, 37)])
def test_render_matches_reference_bits(house, size):
    layout, renderer, rng = house
    w, h = size
    Ks = sample_intrinsics(rng, w, h)
    _, cams = panorama_rig(rng, layout.viewpoints[0], Ks)
    assert NUM_WAVES == 3
    for cam in cams:
        got = renderer.render(cam.K, cam.cam_to_world, w, h)
        want = reference_render(renderer, cam.K, cam.cam_to_world, w, h)
        for a, b in zip(got, want):
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_array_equal(a, b)
    renderer.nthreads = 0  # Open3D's thread count does not change the bits
    again = renderer.render(cams[0].K, cams[0].cam_to_world, w, h)
    renderer.nthreads = 1
    np.testing.assert_array_equal(again[0], reference_render(renderer, cams[0].K, cams[0].cam_to_world, w, h)[0])


def test_render_view_writes_caller_buffers(house):
    layout, renderer, rng = house
    w, h = 24, 16
    cam = panorama_rig(rng, layout.viewpoints[1], sample_intrinsics(rng, w, h))[1][7]
    ids = np.full(2 * w * h, 99, np.int32)
    pts = np.zeros((3, 2 * w * h), np.float32)
    rgb, depth = renderer.render_view(cam.K, cam.cam_to_world, w, h, ids[w * h :], pts[:, w * h :])
    want = renderer.render(cam.K, cam.cam_to_world, w, h)
    np.testing.assert_array_equal(rgb, want[0])
    np.testing.assert_array_equal(depth, want[1])
    np.testing.assert_array_equal(ids[w * h :], want[2].ravel())
    assert (ids[: w * h] == 99).all() and (pts[:, : w * h] == 0).all()
    np.testing.assert_array_equal(pts[:, w * h :].T, want[3].reshape(-1, 3))


def test_pixels_by_object_is_nonzero_per_object():
    rng = np.random.default_rng(0)
    for n_obj in (3, 300, 70000):
        ids = rng.integers(-1, n_obj, 5000).astype(np.int32)
        wanted = sorted(rng.choice(n_obj, min(n_obj, 5), replace=False).tolist()) + [n_obj + 5]
        got = pixels_by_object(ids, wanted)
        assert len(got) == len(wanted)
        for k, g in zip(wanted, got):
            np.testing.assert_array_equal(g, np.nonzero(ids == k)[0])
    assert pixels_by_object(np.array([-1, 2], np.int32), []) == []
    assert pixels_by_object(np.full(4, -1, np.int32), [0])[0].size == 0


@pytest.mark.parametrize("threads", [0, 1])
def test_image_writer_same_bytes_as_direct_writes(tmp_path, threads):
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (12, 20, 3), dtype=np.uint8)
    depth = rng.uniform(0, 5, (12, 20)).astype(np.float32)
    write_color(tmp_path / "a.jpg", rgb, 85)
    write_depth(tmp_path / "a.png", depth)
    with ImageWriter(threads=threads, max_pending_bytes=1) as w:  # every call waits for the one before
        w.view(tmp_path / "b.jpg", rgb, tmp_path / "b.png", depth, 85)
        w.color(tmp_path / "c.jpg", rgb, 85)
        w.depth(tmp_path / "c.png", depth)
    for name in ("b", "c"):
        assert (tmp_path / f"{name}.jpg").read_bytes() == (tmp_path / "a.jpg").read_bytes() == encode_jpeg(rgb, 85)
        assert (tmp_path / f"{name}.png").read_bytes() == (tmp_path / "a.png").read_bytes() == encode_depth(depth)
    assert read_color(tmp_path / "b.jpg").shape == rgb.shape
    np.testing.assert_allclose(read_depth(tmp_path / "b.png"), depth, atol=1.3e-4)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.jpg", "a.png", "b.jpg", "b.png", "c.jpg", "c.png"]


def test_image_writer_raises_the_error_of_a_queued_write(tmp_path):
    w = ImageWriter(threads=1)
    w.color(tmp_path / "ok.jpg", np.zeros((4, 4, 3), np.uint8))
    w.color(tmp_path / "bad.jpg", np.zeros((4, 4), np.uint8))  # not (H, W, 3): fails on the thread
    with pytest.raises(Exception, match="encode_jpeg"):
        w.close()
    assert (tmp_path / "ok.jpg").is_file() and not (tmp_path / "bad.jpg").exists()
    with pytest.raises(RuntimeError), ImageWriter(threads=1) as w2:
        w2.color(tmp_path / "x.jpg", np.zeros((4, 4, 3), np.uint8))
        raise RuntimeError("caller")
