"""Centre visibility: hand-made scenes, and agreement with a dense check against the rendered depth images."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pyarrow.dataset as ds

from m3d2.builder.visibility import MeshRaycaster, centre_visibility
from m3d2.geometry import inside_image, project_points
from m3d2.io.images import depth_image_name, read_depth
from m3d2.io.layout import WorldPaths
from m3d2.io.ply import faces_by_segment, read_house_ply
from m3d2.shards import ShardReader
from m3d2.synth.rig import camera_rotation


def cube(centre, half) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and triangles (12, 3) of an axis-aligned cube."""
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    v = np.asarray(centre) + half * s
    quads = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))
    f = [(q[0], q[1], q[2]) for q in quads] + [(q[0], q[2], q[3]) for q in quads]
    return v, np.array(f)


def six_cameras(origin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One viewpoint: K (1, 6, 3, 3), cam2world (1, 6, 4, 4) looking along 0, 60, ... 300 degrees, sizes."""
    K = np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]])
    T = np.zeros((6, 4, 4))
    for k in range(6):
        T[k, :3, :3] = camera_rotation(np.deg2rad(60 * k), 0.0)
        T[k, :3, 3] = origin
        T[k, 3, 3] = 1
    return np.repeat(K[None, None], 6, axis=1), T[None], np.full((1, 6, 2), [64, 48])


def test_occluded_visible_and_outside_by_hand():
    """Camera 0 looks along +x. Object 1 (a cube at x = 4) sits behind a wall (object 0) at x = 2 that covers
    y in [-0.5, 0.5]; object 2 at (4, 1.5) is beside the wall; object 3 behind the camera is seen by camera 3
    (looking along -x); a centre with no faces of its own (object 4, free space at x = 3, y = -1.5) is seen
    when nothing is in the way."""
    wall_v = np.array([[2, -0.5, -1], [2, 0.5, -1], [2, 0.5, 1], [2, -0.5, 1]], dtype=np.float64)
    wall_f = np.array([[0, 1, 2], [0, 2, 3]])
    verts, faces, ids = [wall_v], [wall_f], [np.zeros(2, dtype=np.int64)]
    n = 4
    for obj, centre in ((1, (4, 0, 0)), (2, (4, 1.5, 0)), (3, (-3, 0, 0))):
        v, f = cube(centre, 0.2)
        verts.append(v)
        faces.append(f + n)
        ids.append(np.full(len(f), obj))
        n += len(v)
    caster = MeshRaycaster(np.concatenate(verts), np.concatenate(faces), np.concatenate(ids))
    K, T, sizes = six_cameras([0.0, 0.0, 0.0])
    centres = np.array([[4, 0, 0], [4, 1.5, 0], [-3, 0, 0], [3, -1.5, 0]], dtype=np.float64)
    bits = centre_visibility(caster, K, T, sizes, centres, np.array([1, 2, 3, 4]))
    assert bits.shape == (1, 4) and bits.dtype == np.uint8
    assert bits[0, 0] == 0  # behind the wall
    assert bits[0, 1] == 1 << 0  # camera 0 only (60-degree cameras with a 65-degree field of view)
    assert bits[0, 2] == 1 << 3
    assert bits[0, 3] == 1 << 0  # 26.6 degrees right of camera 0; 33.4 degrees left of camera 5 (> 32.6)
    # the same scene without the wall: object 1 becomes visible
    caster2 = MeshRaycaster(np.concatenate(verts[1:]), np.concatenate(faces[1:]) - 4, np.concatenate(ids[1:]))
    assert centre_visibility(caster2, K, T, sizes, centres[:1], np.array([1]))[0, 0] == 1


def test_hitting_the_object_itself_first_counts_as_seen():
    """The centre lies inside the object's cube: the ray meets the object's own face first."""
    v, f = cube((3, 0, 0), 0.5)
    caster = MeshRaycaster(v, f, np.full(len(f), 7))
    K, T, sizes = six_cameras([0.0, 0.0, 0.0])
    assert centre_visibility(caster, K, T, sizes, np.array([[3.0, 0, 0]]), np.array([7]))[0, 0] == 1
    # a different object id owning those faces: they now occlude the centre
    assert centre_visibility(caster, K, T, sizes, np.array([[3.0, 0, 0]]), np.array([8]))[0, 0] == 0


def test_empty_inputs():
    v, f = cube((3, 0, 0), 0.5)
    caster = MeshRaycaster(v, f, np.zeros(len(f)))
    K, T, sizes = six_cameras([0.0, 0.0, 0.0])
    assert centre_visibility(caster, K, T, sizes, np.zeros((0, 3)), np.zeros(0)).shape == (1, 0)
    assert centre_visibility(caster, K[:0], T[:0], sizes[:0], np.zeros((2, 3)), np.zeros(2)).shape == (0, 2)


def test_visibility_agrees_with_the_rendered_depth(built, build_world):
    """Dense check: for every (viewpoint, camera, object) whose box centre projects inside the image, the
    depth PNG at that pixel is compared with how far the object reaches along the pixel ray (its first own
    surface, or the centre when the ray misses the object's faces). Seen per depth <=> the depth image is
    not in front of that by more than 2 cm + 1 %. The builder's verdict (bit k of visible_cams, 0 when the
    box is not annotated) must agree for >= 97 % of the pairs."""
    reader = ShardReader(built)
    paths = WorldPaths(build_world)
    agree = total = seen_total = 0
    for scan in sorted({k[0] for k in reader.keys()}):
        sp = paths.scan(scan)
        mesh = read_house_ply(sp.ply)
        groups = faces_by_segment(mesh)
        table = ds.dataset(built / "objects", partitioning="hive").to_table(
            filter=ds.field("scan") == scan, columns=["object_id", "cx", "cy", "cz"])
        ids = table["object_id"].to_numpy()
        centres = np.stack([table[c].to_numpy() for c in ("cx", "cy", "cz")], axis=1)
        scenes = {}
        for oid in ids.tolist():
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(mesh.vertices), o3d.core.Tensor(groups[oid].astype(np.uint32)))
            scenes[oid] = scene
        for _, vp in (k for k in reader.keys() if k[0] == scan):
            s = reader.sample(scan, vp, images=False)
            bits = dict(zip(s.object_ids.tolist(), s.visible_cams.tolist()))
            for k in range(6):
                cam2world = s.cam2ego[k].copy()
                cam2world[:3, 3] += s.position
                depth = read_depth(sp.depth_dir / depth_image_name(vp, 1, k))
                H, W = depth.shape
                uv, z = project_points(s.K[k], cam2world, centres)
                for j in np.flatnonzero(inside_image(uv, z, W, H)):
                    col, row = int(uv[j, 0]), int(uv[j, 1])
                    d = float(depth[row, col]) or np.inf
                    direction = cam2world[:3, :3] @ np.linalg.solve(s.K[k], [col + 0.5, row + 0.5, 1.0])
                    ray = np.r_[cam2world[:3, 3], direction].astype(np.float32)[None]
                    t_own = float(scenes[int(ids[j])].cast_rays(o3d.core.Tensor(ray))["t_hit"].numpy()[0])
                    reach = min(t_own, z[j])  # direction has camera z = 1, so t is a z-depth
                    dense = d >= reach - (0.02 + 0.01 * reach)
                    ours = bool(bits.get(int(ids[j]), 0) >> k & 1)
                    total += 1
                    agree += dense == ours
                    seen_total += ours
    rate = agree / total
    print(f"\nvisibility vs depth images: {agree}/{total} pairs agree ({rate:.4f}); {seen_total} seen")
    assert total > 500 and 0.2 < seen_total / total < 0.95
    assert rate >= 0.97
