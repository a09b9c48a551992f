"""A real-size benchmark world: houses with the size of a Matterport3D scan, in the exact raw formats.

Each house is a ``m3d2 synth`` large-plan house (corridor plan on two levels, about 120-150 panoramas and 400
objects, :func:`m3d2.synth.world.synth_house` with the project's writers), rendered at a small resolution and
then brought to real size with the same readers and writers (``m3d2.io``):

- the mesh is tessellated finely: the largest faces (walls, floors, ceilings) are split 1 -> 4 at their edge
  midpoints until the house has at least ``min_faces`` faces (1.5 M: a real house mesh has 1-2 M). Every split
  keeps the surface and the vertex hull of each object, so its boxes stay the same;
- all 18 images of every panorama become ``width x height`` (1280 x 1024) with K scaled in the ``.house`` I lines
  and the ``.conf``: the colour image is the small render upscaled plus sensor-like noise, so a JPEG has the size
  of a real one (0.26 MB on average at quality 90); the depth PNG is the small depth upscaled (nearest), so its
  values stay real depths. Ray-casting the 2,900 megapixels of a house at full size would take the renderer
  about 64x its 160x128 time (an hour or more on 2 cores); the builder passes the JPEGs through and reads only
  their headers, so their bytes matter and their pixels do not.

The world is cached under ``cache`` keyed by its parameters (one folder per parameter set, one finished house at
a time), so a second run only lists it. One house takes 1-16 min to generate on 2 cores (63 s on an idle AMD
EPYC, 16 min on a loaded Xeon), most of it encoding 2,232 real-size JPEGs and PNGs. Usage::

    .venv/bin/python bench/realsize.py [--scans 4] [--distinct 1] [--cache /tmp/bench15]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import shutil
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from m3d2 import __version__
from m3d2.annotations import SPLITS
from m3d2.io.atomic import write_text_atomic
from m3d2.io.conf import read_conf, write_conf
from m3d2.io.connectivity import write_scans_txt
from m3d2.io.house import read_house, write_house
from m3d2.io.images import color_image_name, depth_image_name, read_color, read_depth, write_color, write_depth
from m3d2.io.layout import WorldPaths
from m3d2.io.ply import HouseMesh, read_house_ply, write_house_ply
from m3d2.synth.world import preset_config, scan_ids, synth_house

DEFAULT_CACHE = "/tmp/bench15"
_DONE = ".realsize-done.json"


@dataclasses.dataclass(frozen=True)
class RealSizeConfig:
    """Everything a real-size house depends on (the cache key). ``plan``/``two_storeys``/``viewpoint_spacing``
    go to ``m3d2 synth`` (preset ``benchmark``), which renders at ``render_width x render_height``; the images
    are then written at ``width x height`` with noise of standard deviation ``noise`` (grey levels)."""

    seed: int = 0
    plan: str = "large"
    two_storeys: float = 1.0
    viewpoint_spacing: float = 2.0
    render_width: int = 160
    render_height: int = 128
    width: int = 1280
    height: int = 1024
    min_faces: int = 1_500_000
    jpeg_quality: int = 90
    noise: float = 6.0

    def key(self) -> str:
        text = json.dumps({**dataclasses.asdict(self), "m3d2": __version__}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]


def subdivide(mesh: HouseMesh, min_faces: int) -> HouseMesh:
    """Split the largest faces 1 -> 4 at their edge midpoints (shared by the faces of an edge) until the mesh has
    at least ``min_faces`` faces. New vertices take the mean normal (renormalised), uv and colour of their edge;
    the four children keep their parent's material, segment and category."""
    v, n, uv, col = mesh.vertices, mesh.normals, mesh.uv, mesh.colors
    f, per_face = mesh.faces, (mesh.material_id, mesh.segment_id, mesh.category_id)
    while len(f) < min_faces:
        tri = v[f]
        area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        k = min(len(f), -(-(min_faces - len(f)) // 3))  # each split adds three faces
        split = np.zeros(len(f), dtype=bool)
        split[np.argsort(-area, kind="stable")[:k]] = True
        fs = f[split]  # (S, 3)
        edges = np.sort(np.stack([fs[:, [0, 1]], fs[:, [1, 2]], fs[:, [2, 0]]], axis=1).reshape(-1, 2), axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        mid = len(v) + inverse.reshape(-1, 3)  # (S, 3) midpoints of edges 01, 12, 20
        a, b = unique[:, 0], unique[:, 1]
        normal = n[a] + n[b]
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        v = np.concatenate([v, (v[a] + v[b]) / 2])
        n = np.concatenate([n, normal.astype(n.dtype)])
        uv = np.concatenate([uv, ((uv[a] + uv[b]) / 2).astype(uv.dtype)])
        col = np.concatenate([col, ((col[a].astype(np.int32) + col[b]) // 2).astype(col.dtype)])
        children = np.concatenate([
            np.stack([fs[:, 0], mid[:, 0], mid[:, 2]], axis=1), np.stack([mid[:, 0], fs[:, 1], mid[:, 1]], axis=1),
            np.stack([mid[:, 2], mid[:, 1], fs[:, 2]], axis=1), mid,
        ])  # fmt: skip
        f = np.concatenate([f[~split], children])
        per_face = tuple(np.concatenate([x[~split], np.tile(x[split], 4)]) for x in per_face)
    return dataclasses.replace(
        mesh,
        vertices=v,
        normals=n,
        uv=uv,
        colors=col,
        faces=f,
        material_id=per_face[0],
        segment_id=per_face[1],
        category_id=per_face[2],
    )


class _Noise:
    """A bank of noise images: each image gets a rolled one (cheap; the JPEG size is that of a noisy photo)."""

    def __init__(self, rng: np.random.Generator, width: int, height: int, sigma: float):
        self.tiles = [rng.normal(0, sigma, (height, width, 3)).astype(np.int16) for _ in range(4)]
        self.rng = rng

    def draw(self) -> tuple[np.ndarray, int, int]:
        i, dy, dx = (int(x) for x in self.rng.integers(1 << 20, size=3))
        return self.tiles[i % len(self.tiles)], dy, dx


def _upscale_view(color_path: Path, depth_path: Path, size: tuple[int, int], tile: tuple, quality: int) -> None:
    W, H = size
    noise, dy, dx = tile
    big = cv2.resize(read_color(color_path), (W, H), interpolation=cv2.INTER_LINEAR).astype(np.int16)
    big += np.roll(noise, (dy % H, dx % W), axis=(0, 1))
    write_color(color_path, np.clip(big, 0, 255).astype(np.uint8), quality=quality)
    depth = read_depth(depth_path)
    write_depth(depth_path, cv2.resize(depth, (W, H), interpolation=cv2.INTER_NEAREST))


def upscale_images(sp, cfg: RealSizeConfig, rng: np.random.Generator, threads: int = 2) -> None:
    """Every image of a scan to ``cfg.width x cfg.height``; K of the .house I lines and the .conf scaled
    (``u -> u * W / w``, pixels from the top-left corner)."""
    W, H = cfg.width, cfg.height
    house = read_house(sp.house)
    noise = _Noise(rng, W, H, cfg.noise)
    images, K = [], {}
    with ThreadPoolExecutor(threads) as pool:  # OpenCV and numpy release the GIL
        jobs = []
        for im in house.images:
            S = np.diag([W / im.width, H / im.height, 1.0])
            scaled = S @ np.asarray(im.K, dtype=np.float64)
            images.append(dataclasses.replace(im, K=tuple(map(tuple, scaled.tolist())), width=W, height=H))
            K[color_image_name(im.name, im.camera, im.yaw)] = S
            jobs.append(
                pool.submit(
                    _upscale_view,
                    sp.color_dir / color_image_name(im.name, im.camera, im.yaw),
                    sp.depth_dir / depth_image_name(im.name, im.camera, im.yaw),
                    (W, H),
                    noise.draw(),
                    cfg.jpeg_quality,
                )
            )
        for job in jobs:
            job.result()
    house.images = images
    write_house(sp.house, house)
    conf = read_conf(sp.conf)
    for c in conf.scans:
        c.K = K[c.color_name] @ np.asarray(c.K)
    write_conf(sp.conf, conf)


def synth_realsize_house(root: Path, scan: str, index: int, cfg: RealSizeConfig) -> dict:
    """Write house ``index`` of the world at ``root`` (scan folder, connectivity) and return its summary."""
    synth = preset_config(
        "benchmark",
        houses=1,
        seed=cfg.seed,
        width=cfg.render_width,
        height=cfg.render_height,
        plan=cfg.plan,
        two_storeys=cfg.two_storeys,
        viewpoint_spacing=cfg.viewpoint_spacing,
        jpeg_quality=cfg.jpeg_quality,
        r2r_paths_per_house=1,
        reverie_paths_per_house=1,
    )
    summary = synth_house(str(root), scan, index, "train", synth)["summary"]
    sp = WorldPaths(root).scan(scan)
    mesh = subdivide(read_house_ply(sp.ply), cfg.min_faces)
    write_house_ply(sp.ply, mesh)
    upscale_images(sp, cfg, np.random.default_rng(np.random.SeedSequence([cfg.seed, index, 0xB16])))
    return {**summary, "faces": int(mesh.num_faces), "vertices": len(mesh.vertices)}


def realsize_world(
    scans: int,
    cfg: RealSizeConfig = RealSizeConfig(),
    cache: str | Path = DEFAULT_CACHE,
    progress: bool = True,
    distinct: int | None = None,
) -> Path:
    """The world folder of ``scans`` real-size scans (all in the train split), generated on first use under
    ``cache`` and reused afterwards (each house is kept once finished; more are added when a later call asks for
    more). Returns the world folder (``v1/scans``, ``connectivity``, ``splits``).

    ``distinct`` (default: ``scans``) houses are generated; scan ``i`` is house ``i % distinct``, the repeats
    under their own scan ids (their ``.house`` renamed, every other file a hard link: no second copy on disk).
    A repeat costs the builder the same work as a new house; the page cache holds its bytes only once."""
    distinct = scans if distinct is None else max(1, min(distinct, scans))
    houses = Path(cache) / f"realsize-{cfg.key()}-houses"
    paths = WorldPaths(houses)
    house_ids = scan_ids(cfg.seed, distinct)
    for i, scan in enumerate(house_ids):
        done = paths.scans_root / scan / _DONE
        if done.exists():
            continue
        shutil.rmtree(paths.scans_root / scan, ignore_errors=True)
        t0 = time.perf_counter()
        summary = synth_realsize_house(houses, scan, i, cfg)
        summary["seconds"] = round(time.perf_counter() - t0, 1)
        write_text_atomic(done, json.dumps(summary, sort_keys=True) + "\n")
        if progress:
            print(
                f"real-size house {scan}: {summary['viewpoints']} panoramas, {summary['objects']} objects, "
                f"{summary['faces']:,} faces in {summary['seconds']} s",
                flush=True,
            )
    names = house_ids + scan_ids(cfg.seed + 1, scans)[: scans - distinct]  # ids of the repeats: another stream
    root = Path(cache) / f"realsize-{cfg.key()}-{scans}x{distinct}"
    if not (root / _DONE).exists():  # the world: hard links into the house cache
        shutil.rmtree(root, ignore_errors=True)
        world = WorldPaths(root)
        for i, scan in enumerate(names):
            source = house_ids[i % distinct]
            _link_scan(paths.scan(source), world.scan(scan), source, scan)
            shutil.copy(paths.connectivity(source), _mkdir(world.connectivity(scan)))
        write_scans_txt(world.connectivity_dir / "scans.txt", names)
        for split in SPLITS:
            write_text_atomic(
                world.splits_dir / f"{split}.txt", "".join(f"{s}\n" for s in names) if split == "train" else ""
            )
        write_text_atomic(root / _DONE, json.dumps({"config": dataclasses.asdict(cfg), "scans": names}) + "\n")
    return root


def _link_scan(src, dst, src_id: str, dst_id: str) -> None:
    """Scan folder ``dst`` as hard links to ``src`` (files named after the scan renamed; the .house rewritten
    with its new name)."""
    for path in sorted(src.root.rglob("*")):
        if path.is_file():
            target = dst.root / path.relative_to(src.root).as_posix().replace(src_id, dst_id)
            _mkdir(target)
            if path == src.house and src_id != dst_id:
                house = read_house(path)
                house.name = dst_id
                write_house(target, house)
            else:
                target.hardlink_to(path)


def _mkdir(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def house_summaries(world: Path) -> dict[str, dict]:
    """The generation summary of the house of every scan of a real-size world (``scan`` in it: the house's id)."""
    scans = WorldPaths(world).scans_root
    return {s.name: json.loads((s / _DONE).read_text()) for s in sorted(scans.iterdir())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=1)
    parser.add_argument("--cache", default=DEFAULT_CACHE)
    parser.add_argument("--distinct", type=int, help="distinct houses (default: --scans; the others repeat them)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(realsize_world(args.scans, RealSizeConfig(seed=args.seed), args.cache, distinct=args.distinct))


if __name__ == "__main__":
    main()
