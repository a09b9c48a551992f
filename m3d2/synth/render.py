"""Ray-cast rendering of the procedural house (Open3D ``RaycastingScene``): colour, z-depth and object ids.

Colour = per-part albedo x a procedural texture that moves with the object (a few sinusoids in the
object's own frame, so orientation is visible in the image) x simple shading (ambient + a light at the
camera). Depth is the camera z-depth in metres (0 where a ray hits nothing).
"""

from __future__ import annotations

from dataclasses import dataclass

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


class Renderer:
    """Renders colour, z-depth and per-pixel object ids of a :class:`SceneMesh`."""

    def __init__(self, mesh: SceneMesh):
        self.mesh = mesh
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
        self._directions: dict = {}

    def cast(self, rays: np.ndarray):
        """Cast (N, 6) float32 rays. Returns t (N,) (inf on a miss), face index (N,) (-1 on a miss), normals (N, 3)."""
        hit = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        face = hit["primitive_ids"].numpy().astype(np.int64)
        face[~np.isfinite(t)] = -1
        return t, face, hit["primitive_normals"].numpy()

    def render(self, K: np.ndarray, cam_to_world: np.ndarray, width: int, height: int):
        """Render one OpenCV camera. Returns rgb uint8 (H, W, 3), depth float32 (H, W) metres, object id int32
        (H, W) (-1 where nothing was hit) and the hit points float32 (H, W, 3) in the world."""
        key = (K.tobytes(), width, height)
        if key not in self._directions:
            d = pixel_directions(K, width, height)
            self._directions[key] = (d, 1.0 / np.linalg.norm(d, axis=1), np.empty((len(d), 6), np.float32))
        directions, inv_norm, rays = self._directions[key]  # the ray buffer is reused (no page faults)
        rays[:, :3] = cam_to_world[:3, 3]
        rays[:, 3:] = directions @ cam_to_world[:3, :3].T.astype(np.float32)
        hit = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        face = hit["primitive_ids"].numpy().astype(np.int64)
        miss = ~np.isfinite(t)
        face[miss] = 0  # shade something harmless, blank it below
        t[miss] = 0.0
        m = self.mesh
        obj = m.face_object[face]
        points = rays[:, :3] + rays[:, 3:] * t[:, None]
        phase = np.einsum("nkd,nd->nk", self._wave_k[obj], points) + self._wave_phase[obj]  # (N, NUM_WAVES)
        texture = 1.0 + self._wave_amp[obj] * np.sin(phase).sum(axis=1)
        lambert = np.abs(np.einsum("nd,nd->n", hit["primitive_normals"].numpy(), rays[:, 3:])) * inv_norm
        light = (0.35 + 0.65 * lambert) * (0.55 + 0.45 / (1.0 + 0.015 * t * t))
        color = self._face_albedo[face] * (texture * light)[:, None]
        color[miss] = 0.0
        rgb = np.clip(color * 255.0 + 0.5, 0, 255).astype(np.uint8).reshape(height, width, 3)
        obj = obj.astype(np.int32)
        obj[miss] = -1
        return rgb, t.reshape(height, width), obj.reshape(height, width), points.reshape(height, width, 3)
