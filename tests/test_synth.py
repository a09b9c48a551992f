"""The procedural world: files, conventions and consistency between the raw formats."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from m3d2.annotations import class_by_mpcat40, load_scan_splits
from m3d2.geometry import invert_rigid, opengl_to_opencv, project_points
from m3d2.io.conf import read_conf
from m3d2.io.connectivity import nav_graph, read_connectivity, read_scans_txt
from m3d2.io.house import read_house, write_house
from m3d2.io.images import parse_image_name, read_color, read_depth
from m3d2.io.layout import WorldPaths
from m3d2.io.ply import read_house_ply
from m3d2.io.tasks import hide_goal, read_bboxes, read_r2r, read_reverie
from m3d2.synth.render import build_scene
from m3d2.synth.world import SynthConfig, house_splits, scan_ids, synth_world


def scans_of(root):
    return read_scans_txt(WorldPaths(root).connectivity_dir / "scans.txt")


def test_tree_and_splits(any_world):
    w = WorldPaths(any_world)
    scans = scans_of(any_world)
    assert len(scans) == 3 and all(len(s) == 11 and s.isalnum() for s in scans)
    splits = load_scan_splits(str(w.splits_dir))
    assert sorted(splits.values()) == ["test", "train", "val_unseen"]
    for scan in scans:
        sp = w.scan(scan)
        for path in (sp.house, sp.ply, sp.conf, w.connectivity(scan)):
            assert path.is_file(), path
        house = read_house(sp.house)
        names = sorted(p.name for p in sp.color_dir.iterdir())
        assert len(names) == 18 * len(house.panoramas)
        assert len(list(sp.depth_dir.iterdir())) == len(names)
        pano, kind, cam, yaw = parse_image_name(names[0])
        assert kind == "i" and cam in (0, 1, 2) and yaw in range(6)
        rgb = read_color(sp.color_dir / names[0])
        assert rgb.shape == (house.images[0].height, house.images[0].width, 3) and rgb.std() > 1  # not blank
    for dataset in ("R2R", "REVERIE"):
        for split in ("train", "val_seen", "val_unseen", "test"):
            assert w.task(dataset, split).is_file()


def test_house_content_all_classes_and_obb_convention(any_world):
    for scan in scans_of(any_world):
        house = read_house(WorldPaths(any_world).scan(scan).house)
        mp = {house.categories[o.category].mpcat40_index for o in house.objects}
        assert set(class_by_mpcat40()) <= mp, "every house holds all 17 classes"
        assert {1, 2, 17} <= mp  # wall, floor, ceiling
        verticals = {o.vertical_axis for o in house.objects}
        assert len(verticals) >= 2, "the vertical axis of O-line boxes varies as in real files"
        for o in house.objects:
            r = np.asarray(o.radii)
            assert r[0] >= r[1] >= r[2] > 0
            assert abs(np.dot(o.axis0, o.axis1)) < 1e-9
        yaws = np.array([o.box()[6] for o in house.objects])
        assert np.ptp(yaws) > 1.0, "objects have arbitrary yaw"


def test_readers_round_trip_synth_output(any_world, tmp_path):
    """Every reader parses what synth wrote, and writing the parsed object back gives the same bytes."""
    from m3d2.io.conf import write_conf
    from m3d2.io.connectivity import write_connectivity
    from m3d2.io.ply import write_house_ply
    from m3d2.io.tasks import write_bboxes, write_r2r, write_reverie

    w = WorldPaths(any_world)
    scan = scans_of(any_world)[0]
    sp = w.scan(scan)
    house = read_house(sp.house)
    mesh = read_house_ply(sp.ply)
    cases = [
        (sp.house, lambda p: write_house(p, house)),
        (sp.ply, lambda p: write_house_ply(p, mesh)),
        (sp.conf, lambda p: write_conf(p, read_conf(sp.conf))),
        (w.connectivity(scan), lambda p: write_connectivity(p, read_connectivity(w.connectivity(scan)))),
        (w.task("R2R", "train"), lambda p: write_r2r(p, read_r2r(w.task("R2R", "train")))),
        (w.task("R2R", "test"), lambda p: write_r2r(p, read_r2r(w.task("R2R", "test")))),
        (w.task("REVERIE", "val_unseen"), lambda p: write_reverie(p, read_reverie(w.task("REVERIE", "val_unseen")))),
        (w.bboxes, lambda p: write_bboxes(p, read_bboxes(w.bboxes))),
    ]
    for original, write in cases:
        copy = tmp_path / original.name
        write(copy)
        assert copy.read_bytes() == original.read_bytes(), original.name
    assert mesh.num_faces > 1000 and mesh.segment_id.max() < len(house.objects)
    assert set(np.unique(mesh.material_id).tolist()) <= {e.id for e in house.segments}
    assert set(np.unique(mesh.category_id).tolist()) <= {c.mapping_index for c in house.categories}
    # Objects listed without faces exist (as in real scans) and are the only ones without faces.
    with_faces = set(np.unique(mesh.segment_id).tolist())
    assert with_faces <= set(range(len(house.objects)))


def test_conf_matches_house_images(any_world):
    """.conf camera-to-world equals the inverse of the .house I-line world-to-camera; K agrees."""
    sp = WorldPaths(any_world).scan(scans_of(any_world)[1])
    house, conf = read_house(sp.house), read_conf(sp.conf)
    by_name = conf.by_color_name()
    assert len(by_name) == len(house.images)
    for im in house.images:
        scan = by_name[f"{im.name}_i{im.camera}_{im.yaw}.jpg"]
        np.testing.assert_allclose(scan.cam_to_world, invert_rigid(np.asarray(im.world_to_camera)), atol=1e-9)
        np.testing.assert_allclose(scan.K, np.asarray(im.K), atol=1e-12)
        np.testing.assert_allclose(scan.cam_to_world[:3, 3], im.position, atol=1e-9)
    fx = np.array([s.K[0, 0] for s in conf.scans])
    np.testing.assert_allclose(fx, 1076 * house.images[0].width / 1280, rtol=0.01)


def test_depth_reprojection_pins_the_camera_convention(tiny_world):
    """Points on the mesh project (with the .conf camera, converted to OpenCV) to pixels whose depth PNG value is
    their camera z-depth, wherever nothing else is in front of them."""
    sp = WorldPaths(tiny_world).scan(scans_of(tiny_world)[0])
    mesh, conf = read_house_ply(sp.ply), read_conf(sp.conf)
    scene = build_scene(mesh.vertices, mesh.faces)
    rng = np.random.default_rng(0)
    tri = mesh.vertices[mesh.faces].astype(np.float64)
    w = rng.dirichlet([1, 1, 1], size=len(tri))
    points = (tri * w[:, :, None]).sum(axis=1)  # one random point per face
    errors, checked = [], 0
    for scan in conf.scans[::7]:
        T = opengl_to_opencv(scan.cam_to_world)
        depth = read_depth(sp.depth_dir / scan.depth_name)
        uv, z = project_points(scan.K, T, points)
        h, wd = depth.shape
        ok = (z > 0.2) & (uv[:, 0] >= 1) & (uv[:, 0] < wd - 1) & (uv[:, 1] >= 1) & (uv[:, 1] < h - 1)
        idx = np.nonzero(ok)[0]
        if len(idx) == 0:
            continue
        # Independent occlusion check: the segment camera -> point is free up to the point.
        origin = np.broadcast_to(T[:3, 3], (len(idx), 3))
        import open3d as o3d

        rays = np.concatenate([origin, points[idx] - origin], axis=1).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        free = t > 1 - 1e-3
        idx = idx[free]
        u, v = uv[idx, 0].astype(int), uv[idx, 1].astype(int)
        # The projection falls somewhere inside a pixel whose depth is sampled at its centre: on slanted
        # surfaces that differs by up to about a pixel footprint (z / fx), so measure errors in footprints.
        errors.append(np.abs(depth[v, u] - z[idx]) / (z[idx] / scan.K[0, 0]))
        checked += len(idx)
    err = np.concatenate(errors)
    assert checked > 500
    assert np.median(err) < 0.5
    assert np.mean(err < 2.0) > 0.8  # the rest sit on depth edges, where the pixel centre sees another surface


def test_depth_backprojection_lands_on_the_mesh(any_world):
    """Exact form of the convention: the ray through a pixel centre (u = col + 0.5, v = row + 0.5) of the
    OpenCV camera, scaled to the PNG's z-depth, ends on the mesh surface (to within the 0.25 mm depth units)."""
    import open3d as o3d

    sp = WorldPaths(any_world).scan(scans_of(any_world)[2])
    mesh, conf = read_house_ply(sp.ply), read_conf(sp.conf)
    scene = build_scene(mesh.vertices, mesh.faces)
    for scan in conf.scans[::17]:
        T = opengl_to_opencv(scan.cam_to_world)
        depth = read_depth(sp.depth_dir / scan.depth_name)
        h, w = depth.shape
        vv, uu = np.mgrid[0:h, 0:w]
        pix = np.stack([uu + 0.5, vv + 0.5, np.ones_like(uu, dtype=float)], -1).reshape(-1, 3)
        cam = (pix @ np.linalg.inv(scan.K).T) * depth.reshape(-1, 1)
        world = cam @ T[:3, :3].T + T[:3, 3]
        valid = depth.reshape(-1) > 0
        dist = scene.compute_distance(o3d.core.Tensor(world[valid].astype(np.float32))).numpy()
        assert np.quantile(dist, 0.99) < 2e-3, scan.depth_name


def test_connectivity_matches_house(any_world):
    w = WorldPaths(any_world)
    for scan in scans_of(any_world):
        house = read_house(w.scan(scan).house)
        nodes = read_connectivity(w.connectivity(scan))
        assert [n.image_id for n in nodes] == [p.name for p in house.panoramas]
        for n, p in zip(nodes, house.panoramas):
            np.testing.assert_allclose(n.position, p.position, atol=1e-9)
            assert 1.4 < n.height < 1.7
        included = [n for n in nodes if n.included]
        assert len(included) >= 8
        g = nav_graph(nodes)
        assert g.number_of_nodes() == len(included)
        lengths = [d["weight"] for _, _, d in g.edges(data=True)]
        assert 0.9 < np.median(lengths) < 3.0


def test_paths_follow_unobstructed_edges(any_world):
    w = WorldPaths(any_world)
    graphs = {s: nav_graph(read_connectivity(w.connectivity(s))) for s in scans_of(any_world)}
    for dataset, reader in (("R2R", read_r2r), ("REVERIE", read_reverie)):
        for split in ("train", "val_seen", "val_unseen"):
            items = reader(w.task(dataset, split))
            assert items, (dataset, split)
            for it in items:
                g = graphs[it.scan]
                assert len(it.path) >= 3
                for a, b in zip(it.path, it.path[1:]):
                    assert g.has_edge(a, b), (it.path_id, a, b)
                assert it.distance == pytest.approx(sum(g[a][b]["weight"] for a, b in zip(it.path, it.path[1:])))
                assert len(it.instructions) == 3 and all(len(s.split()) >= 4 for s in it.instructions)
    test = read_r2r(w.task("R2R", "test"))
    assert test and all(len(it.path) == 1 and it.distance is None for it in test)


def test_the_test_split_hides_its_goals_in_tasks_and_keeps_them_in_answers(any_world):
    """tasks/*_test.json has the official form (start only); answers/ the same entries with full paths."""
    w = WorldPaths(any_world)
    graphs = {s: nav_graph(read_connectivity(w.connectivity(s))) for s in scans_of(any_world)}
    for dataset, reader in (("R2R", read_r2r), ("REVERIE", read_reverie)):
        hidden, full = reader(w.task(dataset, "test")), reader(w.answer(dataset, "test"))
        assert hidden and [hide_goal(it) for it in full] == hidden
        for it in full:
            assert len(it.path) >= 3 and it.distance > 0 and it.path_id is not None
            assert all(graphs[it.scan].has_edge(a, b) for a, b in zip(it.path, it.path[1:]))
        assert {it.scan for it in full}.isdisjoint(it.scan for it in reader(w.task(dataset, "train")))
    assert sorted(p.name for p in w.answers_dir.iterdir()) == ["R2R_test.json", "REVERIE_test.json"]


def test_reverie_targets_are_seen_from_the_goal(any_world):
    w = WorldPaths(any_world)
    bboxes = read_bboxes(w.bboxes)
    items = read_reverie(w.task("REVERIE", "train"))
    assert items
    for it in items:
        seen = bboxes[(it.scan, it.path[-1])]
        assert it.obj_id in seen
        entry = seen[it.obj_id]
        assert len(entry.visible_pos) == len(entry.bbox2d) >= 1
        assert all(0 <= p < 36 for p in entry.visible_pos)


def test_instructions_disambiguate_by_layout(tiny_world):
    texts = []
    w = WorldPaths(tiny_world)
    for split in ("train", "val_seen", "val_unseen", "test"):
        texts += [s for it in read_r2r(w.task("R2R", split)) for s in it.instructions]
    joined = " ".join(texts)
    assert any(k in joined for k in ("closest to the", "furthest from the", " with the "))


def test_scan_ids_and_splits():
    ids = scan_ids(0, 20)
    assert len(set(ids)) == 20 and ids == scan_ids(0, 20) and ids != scan_ids(1, 20)
    assert house_splits(10).count("train") == 6 and house_splits(3) == ["train", "val_unseen", "test"]


def _digest(root):
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_determinism_same_seed_same_bytes(tmp_path):
    cfg = SynthConfig(houses=1, seed=7, width=32, height=24, r2r_paths_per_house=3, reverie_paths_per_house=2)
    synth_world(tmp_path / "a", cfg, workers=1, progress=False)
    synth_world(tmp_path / "b", cfg, workers=1, progress=False)
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")
    meta = json.loads((tmp_path / "a" / "synth.json").read_text())
    assert meta["config"]["seed"] == 7


def test_parallel_workers_write_the_same_bytes(tmp_path):
    cfg = SynthConfig(houses=2, seed=3, width=32, height=24, r2r_paths_per_house=2, reverie_paths_per_house=1)
    synth_world(tmp_path / "one", cfg, workers=1, progress=False)
    synth_world(tmp_path / "two", cfg, workers=2, progress=False)
    assert _digest(tmp_path / "one") == _digest(tmp_path / "two")


def test_cli_synth_and_bad_size(tmp_path, capsys):
    from m3d2.cli import main

    assert main(["synth", "--out", str(tmp_path / "w"), "--houses", "1", "--image-size", "3x", "--quiet"]) == 2
    assert "--image-size" in capsys.readouterr().err


def test_cli_writes_a_world(tmp_path, capsys):
    from m3d2.cli import main

    out = tmp_path / "w"
    args = ["synth", "--out", str(out), "--houses", "1", "--image-size", "32x24", "--r2r-paths", "2",
            "--reverie-paths", "1", "--workers", "1", "--quiet"]
    assert main(args) == 0
    assert "wrote 1 houses" in capsys.readouterr().out
    scan = scans_of(out)[0]
    assert read_color(next(WorldPaths(out).scan(scan).color_dir.iterdir())).shape == (24, 32, 3)


@pytest.mark.slow
def test_full_size_images(tmp_path):
    """Real-size 1280 x 1024 images with real-like intrinsics (fx about 1076)."""
    cfg = SynthConfig(houses=1, width=1280, height=1024, r2r_paths_per_house=2, reverie_paths_per_house=1)
    synth_world(tmp_path, cfg, workers=1, progress=False)
    sp = WorldPaths(tmp_path).scan(scans_of(tmp_path)[0])
    conf = read_conf(sp.conf)
    assert 1068 <= conf.scans[0].K[0, 0] <= 1084
    assert read_depth(sp.depth_dir / conf.scans[0].depth_name).shape == (1024, 1280)


def test_instruction_augmentation_leaves_the_official_splits_unchanged(tmp_path):
    from dataclasses import replace

    cfg = SynthConfig(houses=1, seed=7, width=32, height=24, r2r_paths_per_house=3, reverie_paths_per_house=2)
    synth_world(tmp_path / "a", cfg, workers=1, progress=False)
    synth_world(tmp_path / "b", replace(cfg, aug_paths_per_house=6), workers=1, progress=False)
    tasks_a, tasks_b = tmp_path / "a" / "tasks", tmp_path / "b" / "tasks"
    for f in tasks_a.iterdir():  # every official file, byte for byte
        assert (tasks_b / f.name).read_bytes() == f.read_bytes(), f.name
    from bsg.nav.data import load_episodes
    from bsg.nav.world import NavWorld

    world = NavWorld(tmp_path / "b")
    aug = load_episodes(world, "r2r", "train_aug")
    train = load_episodes(world, "r2r", "train")
    assert len({ep.path_id for ep in aug}) == 6 and not {ep.path_id for ep in aug} & {ep.path_id for ep in train}
    assert {ep.scan for ep in aug} <= {ep.scan for ep in train}
    assert load_episodes(world, "reverie", "train_aug")
