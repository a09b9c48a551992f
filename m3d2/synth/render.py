"""Ray-cast rendering of the procedural house (Open3D ``RaycastingScene``): colour, z-depth and object ids.

Colour = per-part albedo x a procedural texture that moves with the object (a few sinusoids in the
object's own frame, so orientation is visible in the image) x simple shading (ambient + a light at the
camera). Depth is the camera z-depth in metres (0 where a ray hits nothing).
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d

from m3d2.geometry import rotation_z
from m3d2.synth.layout import SceneObject
from m3d2.synth.rig import pixel_directions

NUM_WAVES = 3


@dataclass
class SceneMesh:
    """The whole house as one triangle soup with per-face labels.

    ``face_object`` (F,) is the index of the object (the .house O index) and ``face_part`` (F,) the global part
    index (one .house E segment per part); parts carry ``part_color`` (P, 3) and ``part_object`` (P,).
    """

    vertices: np.ndarray  # (V, 3) float64
    vertex_colors: np.ndarray  # (V, 3) float64 in [0, 1]
    faces: np.ndarray  # (F, 3) int64
    face_object: np.ndarray
    face_part: np.ndarray
    part_color: np.ndarray
    part_object: np.ndarray
    object_yaw: np.ndarray  # (O,) for textures
    object_origin: np.ndarray  # (O, 3)
    wave_dirs: np.ndarray  # (O, NUM_WAVES, 3) spatial frequency vectors, cycles per metre
    wave_phase: np.ndarray  # (O, NUM_WAVES)
    wave_amp: np.ndarray  # (O,)


def assemble(objects: list[SceneObject]) -> SceneMesh:
    """Concatenate the parts of all objects (objects flagged ``face_less`` contribute no faces)."""
    verts, colors, faces, f_obj, f_part, p_color, p_obj = [], [], [], [], [], [], []
    nv = 0
    part_index = 0
    for oi, o in enumerate(objects):
        for p in o.parts:
            if not o.face_less:
                verts.append(p.vertices)
                colors.append(np.broadcast_to(p.color, p.vertices.shape))
                faces.append(p.faces + nv)
                f_obj.append(np.full(len(p.faces), oi, dtype=np.int32))
                f_part.append(np.full(len(p.faces), part_index, dtype=np.int32))
                nv += len(p.vertices)
            p_color.append(p.color)
            p_obj.append(oi)
            part_index += 1
    n = len(objects)
    dirs = np.zeros((n, NUM_WAVES, 3))
    phase = np.zeros((n, NUM_WAVES))
    amp = np.zeros(n)
    for oi, o in enumerate(objects):
        rng = np.random.default_rng(o.texture_seed)
        d = rng.normal(size=(NUM_WAVES, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        dirs[oi] = d * rng.uniform(1.5, 9.0, (NUM_WAVES, 1))
        phase[oi] = rng.uniform(0, 2 * np.pi, NUM_WAVES)
        amp[oi] = {"wall": 0.03, "ceiling": 0.02, "floor": 0.12}.get(o.name, rng.uniform(0.08, 0.2))
    return SceneMesh(
        np.concatenate(verts),
        np.concatenate(colors),
        np.concatenate(faces).astype(np.int64),
        np.concatenate(f_obj),
        np.concatenate(f_part),
        np.array(p_color),
        np.array(p_obj, dtype=np.int32),
        np.array([o.yaw for o in objects]),
        np.array([o.position for o in objects]),
        dirs,
        phase,
        amp,
    )


def build_scene(vertices: np.ndarray, faces: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """An Open3D ray casting scene of one triangle mesh (primitive ids are face indices)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
        o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)),
    )
    return scene


# OpenBLAS runs a float32 matrix product on several threads once M * N * K passes 4 * 65536; the ray
# directions are rotated in chunks below that, so a render never wakes BLAS threads (they spin, stealing
# the core of the other house worker). Each output element is the same dot product either way.
_BLAS_ROWS = 16384

# Rows of the per-face shading table (gathered per pixel, one contiguous plane each): the world-frame wave
# vectors (NUM_WAVES x 3, wave-major), the wave phases, the texture amplitude and the RGB albedo.
_K, _PHASE, _AMP, _ALBEDO = 0, 3 * NUM_WAVES, 4 * NUM_WAVES, 4 * NUM_WAVES + 1
_TABLE_ROWS = _ALBEDO + 3


def cast_threads() -> int:
    """Open3D threads per ray cast for a house renderer: 1 in a worker process of a pool (the pool's
    ``--workers`` processes already share the cores), else 0 (all cores)."""
    return 1 if multiprocessing.parent_process() is not None else 0


class Renderer:
    """Renders colour, z-depth and per-pixel object ids of a :class:`SceneMesh`.

    ``nthreads`` is Open3D's thread count for casting rays (0: all cores); a house worker of a process pool
    sets it to 1 so that the workers do not oversubscribe the cores. The images do not depend on it.

    Shading works on contiguous per-pixel planes (one 1-D array per quantity): the arithmetic is that of
    the original (N, 3)-shaped formulas, op for op and in the same order, so the bytes are unchanged.
    """

    def __init__(self, mesh: SceneMesh, nthreads: int = 0):
        self.mesh = mesh
        self.nthreads = nthreads
        self.scene = build_scene(mesh.vertices, mesh.faces)
        # Texture waves in the world frame: k . R^T (p - o) = (R k) . p - (R k) . o.
        R = rotation_z(mesh.object_yaw)  # (O, 3, 3)
        k_world = np.einsum("oij,okj->oki", R, mesh.wave_dirs)  # (O, NUM_WAVES, 3)
        self._wave_k = (2 * np.pi * k_world).astype(np.float32)
        self._wave_phase = (mesh.wave_phase - 2 * np.pi * np.einsum("okd,od->ok", k_world, mesh.object_origin)).astype(
            np.float32
        )
        self._wave_amp = mesh.wave_amp.astype(np.float32)
        self._face_albedo = mesh.part_color[mesh.face_part].astype(np.float32)
        # Per-face shading constants, one row per quantity, with one more column (index F, where a miss lands):
        # zero waves and black albedo, so a missed pixel shades to exactly 0 (as blanking it did), object -1.
        nf = len(mesh.faces)
        fo = mesh.face_object
        table = np.zeros((_TABLE_ROWS, nf + 1), np.float32)
        table[_K : _K + 3 * NUM_WAVES, :nf] = self._wave_k[fo].reshape(nf, 3 * NUM_WAVES).T
        table[_PHASE : _PHASE + NUM_WAVES, :nf] = self._wave_phase[fo].T
        table[_AMP, :nf] = self._wave_amp[fo]
        table[_ALBEDO : _ALBEDO + 3, :nf] = self._face_albedo.T
        self._table = table
        self._face_object_ext = np.append(fo.astype(np.int32), np.int32(-1))
        self._num_faces = nf
        self._directions: dict = {}

    def cast(self, rays: np.ndarray):
        """Cast (N, 6) float32 rays. Returns t (N,) (inf on a miss), face index (N,) (-1 on a miss), normals (N, 3)."""
        hit = self.scene.cast_rays(o3d.core.Tensor(rays), nthreads=self.nthreads)
        t = hit["t_hit"].numpy()
        face = hit["primitive_ids"].numpy().astype(np.int64)
        face[~np.isfinite(t)] = -1
        return t, face, hit["primitive_normals"].numpy()

    def _buffers(self, K: np.ndarray, width: int, height: int):
        """Per (K, size): camera-frame directions, their inverse norms and scratch planes (reused: no page
        faults)."""
        key = (K.tobytes(), width, height)
        if key not in self._directions:
            d = pixel_directions(K, width, height)
            n = len(d)
            self._directions[key] = (
                d,
                1.0 / np.linalg.norm(d, axis=1),
                np.empty((n, 3), np.float32),  # world directions
                np.empty((_TABLE_ROWS, n), np.float32),  # the gathered table
                np.empty((NUM_WAVES, n), np.float32),  # wave phases
                np.empty((6, n), np.float32),  # scratch
                np.empty((n, 1, 6), np.float32),  # rays
            )
        return self._directions[key]

    def render_view(
        self,
        K: np.ndarray,
        cam_to_world: np.ndarray,
        width: int,
        height: int,
        ids_out: np.ndarray,
        points_out: np.ndarray,
    ):
        """Render one OpenCV camera into caller buffers. Returns rgb uint8 (H, W, 3) and depth float32 (H, W)
        metres (0 where nothing was hit), both new arrays; writes the object ids int32 (H * W,) (-1 where nothing
        was hit) to ``ids_out`` and the world hit points (3, H * W) float32 (the camera centre on a miss) to
        ``points_out`` (each row contiguous), pixels row-major."""
        directions, inv_norm, dirs, g, phase, tmp, rays = self._buffers(K, width, height)
        n = len(directions)
        rot = cam_to_world[:3, :3].T.astype(np.float32)
        for s in range(0, n, _BLAS_ROWS):
            np.matmul(directions[s : s + _BLAS_ROWS], rot, out=dirs[s : s + _BLAS_ROWS])
        origin = cam_to_world[:3, 3].astype(np.float32)
        d, o = tmp[:3], tmp[3:]
        np.copyto(d, dirs.T)  # direction planes
        for c in range(3):
            o[c].fill(origin[c])
        cv2.merge([p.reshape(n, 1) for p in (*o, *d)], dst=rays)  # interleaved (N, 6) rays
        hit = self.scene.cast_rays(o3d.core.Tensor(rays.reshape(n, 6)), nthreads=self.nthreads)
        t = hit["t_hit"].numpy()
        miss = ~np.isfinite(t)
        t[miss] = 0.0
        face = hit["primitive_ids"].numpy().astype(np.intp)
        np.minimum(face, self._num_faces, out=face)  # a miss (INVALID_ID) -> the extra column
        np.take(self._face_object_ext, face, out=ids_out, mode="clip")
        for row in range(_TABLE_ROWS):
            np.take(self._table[row], face, out=g[row], mode="clip")
        # Hit points p = o + d t.
        for c in range(3):
            np.multiply(d[c], t, out=points_out[c])
            points_out[c] += origin[c]
        # Texture: 1 + a * sum_k sin(k_k . p + phase_k), each dot product summed in coordinate order.
        prod = tmp[3]
        for w in range(NUM_WAVES):
            k = g[_K + 3 * w : _K + 3 * w + 3]
            np.multiply(k[0], points_out[0], out=phase[w])
            for c in (1, 2):
                np.multiply(k[c], points_out[c], out=prod)
                phase[w] += prod
            phase[w] += g[_PHASE + w]
        np.sin(phase, out=phase)
        shade = tmp[4]
        np.add(phase[0], phase[1], out=shade)
        for w in range(2, NUM_WAVES):
            shade += phase[w]
        shade *= g[_AMP]
        shade += 1.0
        # Light: (0.35 + 0.65 |n . d| / |d|) (0.55 + 0.45 / (1 + 0.015 t^2)).
        normals = hit["primitive_normals"].numpy()
        lam = tmp[5]
        np.multiply(normals[:, 0], d[0], out=lam)
        for c in (1, 2):
            np.multiply(normals[:, c], d[c], out=prod)
            lam += prod
        np.abs(lam, out=lam)
        lam *= inv_norm
        lam *= 0.65
        lam += 0.35
        fall = d[0]  # the direction planes are no longer needed
        np.multiply(t, 0.015, out=fall)
        fall *= t
        fall += 1.0
        np.divide(0.45, fall, out=fall)
        fall += 0.55
        lam *= fall
        shade *= lam
        # Colour: albedo x shade, to uint8 with rounding (the table rows are a gathered copy: in place).
        channels = []
        for c in range(3):
            color = g[_ALBEDO + c]
            color *= shade
            color *= 255.0
            color += 0.5
            np.clip(color, 0, 255, out=color)
            channels.append(color.astype(np.uint8).reshape(height, width))
        return cv2.merge(channels), t.reshape(height, width)

    def render(self, K: np.ndarray, cam_to_world: np.ndarray, width: int, height: int):
        """Render one OpenCV camera. Returns rgb uint8 (H, W, 3), depth float32 (H, W) metres, object id int32
        (H, W) (-1 where nothing was hit) and the hit points float32 (H, W, 3) in the world."""
        ids = np.empty(width * height, np.int32)
        points = np.empty((3, width * height), np.float32)
        rgb, depth = self.render_view(K, cam_to_world, width, height, ids, points)
        return rgb, depth, ids.reshape(height, width), points.T.reshape(height, width, 3)


def pixels_by_object(ids: np.ndarray, objects) -> list[np.ndarray]:
    """For each object id in ``objects`` (distinct, >= 0), the ascending indices ``i`` with ``ids[i] == id``
    (int32 ``ids``, -1 = nothing): ``np.nonzero(ids == id)[0]`` for each, from one stable sort of the wanted
    pixels instead of one pass over all pixels per object."""
    objects = np.asarray(objects, dtype=np.int64)
    if objects.size == 0:
        return []
    want = np.zeros(max(int(objects.max()), int(ids.max(initial=-1))) + 2, dtype=bool)  # index: id + 1
    want[objects + 1] = True
    sel = np.flatnonzero(want[ids + 1])
    key = ids[sel]
    if len(want) <= 1 << 16:
        key = key.astype(np.uint16)  # numpy sorts 16-bit keys stably by radix
    order = np.argsort(key, kind="stable")
    sel, key = sel[order], key[order]
    lo = np.searchsorted(key, objects, side="left")
    hi = np.searchsorted(key, objects, side="right")
    return [sel[a:b] for a, b in zip(lo, hi)]
