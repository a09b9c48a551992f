"""Amodal centre visibility: which of a viewpoint's six cameras see an object's box centre.

Camera ``k`` of viewpoint ``v`` sees object ``m`` when the centre projects inside the image with positive
depth (:func:`m3d2.geometry.inside_image`) and the segment from the camera centre to the object centre hits
no face of any other object first. One ray per (viewpoint, camera, object) that passes the projection test,
cast with Open3D ``RaycastingScene`` over the whole house mesh; the first hit decides: none before the centre,
or a face of the object itself (the centre lies inside the object), means seen; a face of anything else
(walls and unlabelled faces included) means occluded. The full box is kept however much of it is hidden.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from m3d2.geometry import inside_image

# Rays per cast_rays call: bounds the temporaries.
_CHUNK = 1 << 20
# A hit counts as before the centre when its ray parameter is below 1 - _EPS (the centre is at t = 1).
_EPS = 1e-5


class MeshRaycaster:
    """First hits of rays against a triangle mesh whose faces carry an object id (``segment_id``)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, face_object: np.ndarray):
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)),
        )
        self.face_object = np.asarray(face_object, dtype=np.int64)

    def first_hit(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) ray parameter of the first hit (inf on a miss, in units of the direction length) and (N,) object
        id of the hit face (-2 on a miss) for rays ``origins + t * directions`` (N, 3)."""
        n = len(origins)
        t_out = np.full(n, np.inf)
        obj_out = np.full(n, -2, dtype=np.int64)
        for start in range(0, n, _CHUNK):
            sl = slice(start, min(n, start + _CHUNK))
            rays = np.concatenate([origins[sl], directions[sl]], axis=1).astype(np.float32)
            hit = self.scene.cast_rays(o3d.core.Tensor(rays))
            t = hit["t_hit"].numpy().astype(np.float64)
            face = hit["primitive_ids"].numpy().astype(np.int64)
            ok = np.isfinite(t)
            t_out[sl] = t
            obj_out[sl][ok] = self.face_object[face[ok]]
        return t_out, obj_out


def centre_visibility(raycaster: MeshRaycaster, K: np.ndarray, cam2world: np.ndarray, sizes: np.ndarray,
                      centres: np.ndarray, object_ids: np.ndarray) -> np.ndarray:
    """(V, M) uint8 bitmask, bit k set when camera k of viewpoint v sees the centre of object m.

    ``K`` (V, C, 3, 3), ``cam2world`` (V, C, 4, 4) OpenCV cameras, ``sizes`` (V, C, 2) ``(width, height)``,
    ``centres`` (M, 3) world box centres, ``object_ids`` (M,) the ids carried by the objects' own faces.
    """
    V, C = K.shape[:2]
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    object_ids = np.asarray(object_ids, dtype=np.int64)
    origins, directions, ray_vp, ray_cam, ray_obj = [], [], [], [], []
    for v in range(V):  # one viewpoint at a time bounds the (C, M, 3) temporaries
        R, origin = cam2world[v, :, :3, :3], cam2world[v, :, :3, 3]  # (C, 3, 3), (C, 3)
        offset = centres[None] - origin[:, None]  # (C, M, 3) camera centre -> object centre
        cam = np.einsum("cji,cmj->cmi", R, offset)  # R^T offset: the centre in the camera frame
        pix = np.einsum("cij,cmj->cmi", K[v], cam)
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = pix[..., :2] / pix[..., 2:3]
        for c in range(C):
            inside = inside_image(uv[c], cam[c, :, 2], int(sizes[v, c, 0]), int(sizes[v, c, 1]))
            m = np.flatnonzero(inside)
            origins.append(np.broadcast_to(origin[c], (len(m), 3)))
            directions.append(offset[c, m])
            ray_vp.append(np.full(len(m), v))
            ray_cam.append(np.full(len(m), c))
            ray_obj.append(m)
    bits = np.zeros((V, len(centres)), dtype=np.uint8)
    if not any(len(m) for m in ray_obj):
        return bits
    vi, ci, mi = (np.concatenate(a) for a in (ray_vp, ray_cam, ray_obj))
    t, hit_obj = raycaster.first_hit(np.concatenate(origins), np.concatenate(directions))
    seen = (t >= 1.0 - _EPS) | (hit_obj == object_ids[mi])
    np.bitwise_or.at(bits, (vi[seen], mi[seen]), (1 << ci[seen]).astype(np.uint8))
    return bits
