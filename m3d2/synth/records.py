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
from m3d2.synth.catalog import EXTRA_KINDS, KINDS, LEVEL_STRUCTURE, MPCAT40_NAMES, STRUCTURE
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


def category_table(used: set[str] = frozenset()) -> list[tuple[str, int]]:
    """(mapping name, mpcat40 index) of every category the generator uses, in C-line order; the categories of the
    large houses (extra kinds, stairs, railing) only where ``used`` names them."""
    base = [(name, mp) for name, mp in STRUCTURE.items()]
    base += [(k.name, k.mpcat40) for k in KINDS.values() if k.name not in EXTRA_KINDS]
    extra = [(n, KINDS[n].mpcat40) for n in EXTRA_KINDS] + list(LEVEL_STRUCTURE.items())
    return base + [(n, mp) for n, mp in extra if n in used]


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


def _regions(layout: Layout) -> tuple[list, list, list, list, np.ndarray, np.ndarray]:
    """The rooms in the world frame: (regions, floor surfaces, floor corner vertices, levels, house box lo, hi)."""
    T = layout.transform
    R, shift = T[:3, :3], T[:3, 3]
    floor_z = shift[2]
    regions, surfaces, vertices = [], [], []
    by_level: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for r in layout.rooms:
        corners = np.array([[r.lo[0], r.lo[1], 0], [r.hi[0], r.lo[1], 0], [r.hi[0], r.hi[1], 0], [r.lo[0], r.hi[1], 0]])
        world = corners @ R.T + shift
        z0 = floor_z + r.base
        lo = np.r_[world[:, :2].min(0), z0]
        hi = np.r_[world[:, :2].max(0), z0 + r.height]
        by_level.setdefault(r.level, []).append((lo, hi))
        if r.base:
            world = world + [0.0, 0.0, r.base]
        center = world.mean(axis=0)
        regions.append(HouseRegion(r.index, r.level, r.code, center, lo, hi, r.height))
        surfaces.append(HouseSurface(r.index, r.index, "floor", center, (0.0, 0.0, 1.0), lo, np.r_[hi[:2], z0]))
        for p in world:
            vertices.append(HouseVertex(len(vertices), r.index, None, p, (0.0, 0.0, 1.0)))
    levels = []
    for level in sorted(by_level):
        l_lo = np.min([b[0] for b in by_level[level]], axis=0)
        l_hi = np.max([b[1] for b in by_level[level]], axis=0)
        levels.append(HouseLevel(level, len(by_level[level]), None, (l_lo + l_hi) / 2, l_lo, l_hi))
    lo = np.min([lv.bbox_lo for lv in levels], axis=0)
    hi = np.max([lv.bbox_hi for lv in levels], axis=0)
    return regions, surfaces, vertices, levels, lo, hi


def _portals(layout: Layout) -> list[HousePortal]:
    """One portal per door: its opening's box in the world frame, raised to its room's storey."""
    T = layout.transform
    R, shift = T[:3, :3], T[:3, 3]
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
        if layout.rooms[d.rooms[0]].base:
            ends = ends + [0.0, 0.0, layout.rooms[d.rooms[0]].base]
        portals.append(HousePortal(len(portals), d.rooms[0], d.rooms[1], "door", ends.min(0), ends.max(0)))
    return portals


def _panoramas(panoramas: list[Panorama], width: int, height: int) -> tuple[list[HousePanorama], list[HouseImage]]:
    """The P-lines and, per panorama in order, the I-lines of its cameras (extrinsics as world-to-camera)."""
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
    return pano_records, images


def _objects(rng, layout: Layout, cat_index: dict[str, int]) -> tuple[list[HouseObject], list[HouseSegment]]:
    """The O-lines (one box per object, axes signed from ``rng``) and the E-lines (one segment per part with
    faces, numbered within its region)."""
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
    return objects, segments


def house_records(
    rng, scan: str, layout: Layout, mesh: SceneMesh, panoramas: list[Panorama], width: int, height: int
) -> House:
    """The .house records of a laid-out house and its panoramas (``rng`` signs the object box axes)."""
    cats = category_table({o.name for o in layout.objects})
    cat_index = {name: i for i, (name, _) in enumerate(cats)}
    categories = [HouseCategory(i, i + 1, name, mp, MPCAT40_NAMES[mp]) for i, (name, mp) in enumerate(cats)]
    regions, surfaces, vertices, levels, lo, hi = _regions(layout)
    portals = _portals(layout)
    pano_records, images = _panoramas(panoramas, width, height)
    objects, segments = _objects(rng, layout, cat_index)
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
