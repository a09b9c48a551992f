"""Turn a laid-out house and its panoramas into the raw Matterport3D records (.house, .ply, .conf)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from m3d2.geometry import invert_rigid, opengl_to_opencv, rotation_z
from m3d2.io.conf import CameraConf, ConfScan
from m3d2.io.house import (
    House,
    HouseCategory,
    HouseImage,
    HouseLevel,
    HouseObject,
    HousePanorama,
    HousePortal,
    HouseRegion,
    HouseSegment,
    HouseSurface,
    HouseVertex,
)
from m3d2.io.images import color_image_name, depth_image_name
from m3d2.io.ply import HouseMesh
from m3d2.synth.catalog import KINDS, MPCAT40_NAMES, STRUCTURE
from m3d2.synth.layout import Layout, SceneObject
from m3d2.synth.render import SceneMesh
from m3d2.synth.rig import RigCamera


@dataclass
class Panorama:
    """A viewpoint: its name, region, camera centre (3,) and its 18 cameras (OpenCV)."""

    name: str
    region: int
    position: np.ndarray
    heading_offset: float
    cameras: list[RigCamera]


def category_table() -> list[tuple[str, int]]:
    """(mapping name, mpcat40 index) of every category the generator uses, in C-line order."""
    return [(name, mp) for name, mp in STRUCTURE.items()] + [(k.name, k.mpcat40) for k in KINDS.values()]


def _obb_axes(rng, obj: SceneObject) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The O-line box of an object in the real convention: axes a0, a1 (a2 = a0 x a1), half extents sorted
    r0 >= r1 >= r2; which axis is vertical follows from the sizes (any of the three can be)."""
    b = obj.box()
    R = rotation_z(b[6])
    axes = [R[:, 0], R[:, 1], np.array([0.0, 0.0, 1.0])]
    half = b[3:6] / 2
    order = np.argsort(-half, kind="stable")
    a0, a1 = axes[order[0]] * rng.choice([-1.0, 1.0]), axes[order[1]] * rng.choice([-1.0, 1.0])
    return b[:3], a0, a1, half[order]


def house_records(
    rng, scan: str, layout: Layout, mesh: SceneMesh, panoramas: list[Panorama], width: int, height: int
) -> House:
    cats = category_table()
    cat_index = {name: i for i, (name, _) in enumerate(cats)}
    categories = [HouseCategory(i, i + 1, name, mp, MPCAT40_NAMES[mp]) for i, (name, mp) in enumerate(cats)]
    T = layout.transform
    R, shift = T[:3, :3], T[:3, 3]
    floor_z = shift[2]

    regions, surfaces, vertices = [], [], []
    all_lo, all_hi = [], []
    for r in layout.rooms:
        corners = np.array([[r.lo[0], r.lo[1], 0], [r.hi[0], r.lo[1], 0], [r.hi[0], r.hi[1], 0], [r.lo[0], r.hi[1], 0]])
        world = corners @ R.T + shift
        lo = np.r_[world[:, :2].min(0), floor_z]
        hi = np.r_[world[:, :2].max(0), floor_z + r.height]
        all_lo.append(lo)
        all_hi.append(hi)
        center = world.mean(axis=0)
        regions.append(HouseRegion(r.index, 0, r.code, center, lo, hi, r.height))
        surfaces.append(HouseSurface(r.index, r.index, "floor", center, (0.0, 0.0, 1.0), lo, np.r_[hi[:2], floor_z]))
        for p in world:
            vertices.append(HouseVertex(len(vertices), r.index, None, p, (0.0, 0.0, 1.0)))
    lo, hi = np.min(all_lo, axis=0), np.max(all_hi, axis=0)
    levels = [HouseLevel(0, len(regions), None, (lo + hi) / 2, lo, hi)]

    portals = []
    for d in layout.doors:
        a = (
            np.array([d.line, d.center - d.width / 2, 0])
            if d.axis == 0
            else np.array([d.center - d.width / 2, d.line, 0])
        )
        b = (
            np.array([d.line, d.center + d.width / 2, d.height])
            if d.axis == 0
            else np.array([d.center + d.width / 2, d.line, d.height])
        )
        ends = np.array([a, b]) @ R.T + shift
        portals.append(HousePortal(len(portals), d.rooms[0], d.rooms[1], "door", ends.min(0), ends.max(0)))

    pano_records, images = [], []
    for pi, p in enumerate(panoramas):
        pano_records.append(HousePanorama(p.name, pi, p.region, p.position))
        for cam in p.cameras:
            gl = opengl_to_opencv(cam.cam_to_world)
            images.append(
                HouseImage(
                    len(images),
                    pi,
                    p.name,
                    cam.camera,
                    cam.yaw,
                    invert_rigid(gl),
                    cam.K,
                    width,
                    height,
                    cam.cam_to_world[:3, 3],
                )
            )

    objects, segments = [], []
    region_seg_count: dict[int, int] = {}
    for oi, o in enumerate(layout.objects):
        center, a0, a1, radii = _obb_axes(rng, o)
        objects.append(HouseObject(oi, o.region, cat_index[o.name], center, a0, a1, radii))
        for p in o.parts:
            local = region_seg_count.get(o.region, 0)
            region_seg_count[o.region] = local + 1
            if not o.face_less:
                tri = p.vertices[p.faces]
                areas = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2
                centroid = (tri.mean(axis=1) * areas[:, None]).sum(0) / areas.sum()
                segments.append(
                    HouseSegment(
                        len(segments),
                        oi,
                        o.region * 1_000_000 + local,
                        float(areas.sum()),
                        centroid,
                        p.vertices.min(0),
                        p.vertices.max(0),
                    )
                )
    return House(
        scan,
        None,
        lo,
        hi,
        levels,
        regions,
        portals,
        surfaces,
        vertices,
        pano_records,
        images,
        categories,
        objects,
        segments,
    )


def mesh_records(layout: Layout, mesh: SceneMesh, house: House) -> HouseMesh:
    """The house mesh with per-face labels: ``segment_id`` = object index, ``material_id`` = the E-line id of
    the face's part, ``category_id`` = the 1-based category mapping index."""
    num_parts = sum(len(o.parts) for o in layout.objects)
    lut = np.full(num_parts, -1, dtype=np.int64)
    k = n = 0
    for o in layout.objects:
        for _ in o.parts:
            if not o.face_less:
                lut[k] = house.segments[n].id
                n += 1
            k += 1
    cat_of_obj = np.array([house.categories[o.category].mapping_index for o in house.objects])
    normals = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).vertex_normals
    return HouseMesh(
        vertices=mesh.vertices,
        normals=normals,
        uv=np.zeros((len(mesh.vertices), 2)),
        colors=np.clip(mesh.vertex_colors * 255 + 0.5, 0, 255).astype(np.uint8),
        faces=mesh.faces,
        material_id=lut[mesh.face_part],
        segment_id=mesh.face_object,
        category_id=cat_of_obj[mesh.face_object],
    )


def conf_records(panoramas: list[Panorama]) -> CameraConf:
    """One ``scan`` line per image in (panorama, camera, yaw) order; poses stored as OpenGL cameras."""
    scans = []
    for p in panoramas:
        for cam in p.cameras:
            scans.append(
                ConfScan(
                    depth_image_name(p.name, cam.camera, cam.yaw),
                    color_image_name(p.name, cam.camera, cam.yaw),
                    cam.K,
                    opengl_to_opencv(cam.cam_to_world),
                )
            )
    return CameraConf(scans)
