"""Benchmark ``m3d2 build`` on a procedural world: throughput against reading the input bytes, 1 vs 2 workers,
the cost of each stage of one scan, peak memory, and the box quality of vertex vs surface PCA.

Baselines: reading every byte the build consumes (``.house``, ``.ply``, ``.conf``, connectivity and the six
horizontal JPEGs of every viewpoint) with the files in the page cache, and copying those bytes once (read +
write: the floor of any builder that passes the JPEGs through into its own files). The six horizontal images
of every panorama are first upscaled to the real 1280 x 1024 (with noise, so the JPEGs have real sizes,
~0.3 MB) and their K scaled to match, so the byte volume per viewpoint is that of Matterport3D (meshes and
object counts stay those of the generator). Each timing is the best of ``--repeats`` runs. Usage::

    .venv/bin/python bench/bench_build.py [--houses 4] [--image-size 320x256] [--world DIR] [--repeats 2]
        [--real-size 1280x1024 | none]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import shutil
import tempfile
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np

from m3d2.build.boxes import object_boxes, pca_box
from m3d2.build.config import BuildConfig, RunOptions
from m3d2.build.runner import run_build
from m3d2.build.scan import annotate, build_scan
from m3d2.build.task import ScanTask, input_files
from m3d2.build.viewpoints import scan_viewpoints
from m3d2.build.visibility import MeshRaycaster
from m3d2.eval.iou import paired_box_iou_3d
from m3d2.io.conf import read_conf, write_conf
from m3d2.io.connectivity import read_connectivity
from m3d2.io.house import read_house, write_house
from m3d2.io.images import color_image_name, read_color, write_color
from m3d2.io.layout import WorldPaths
from m3d2.io.ply import faces_by_segment, read_house_ply
from m3d2.synth.cli import parse_size
from m3d2.synth.world import SynthConfig, synth_world


def realistic_images(world: Path, size: tuple[int, int], seed: int = 0) -> None:
    """Give the six horizontal images of every panorama the real resolution (1280 x 1024) and a real JPEG size:
    upscale them, add sensor-like noise, and scale their K in the .house I lines and the .conf to match
    (``u -> u * W / w`` with pixels from the top-left corner). Only what the build reads is changed."""
    W, H = size
    rng = np.random.default_rng(seed)
    paths = WorldPaths(world)
    for scan in sorted(p.name for p in paths.scans_root.iterdir()):
        sp = paths.scan(scan)
        house = read_house(sp.house)
        images = []
        for im in house.images:
            if im.camera == 1:
                S = np.diag([W / im.width, H / im.height, 1.0])
                rgb = read_color(sp.color_dir / color_image_name(im.name, 1, im.yaw))
                big = cv2.resize(rgb, (W, H), interpolation=cv2.INTER_CUBIC).astype(np.int16)
                big = np.clip(big + rng.normal(0, 6, big.shape), 0, 255).astype(np.uint8)
                write_color(sp.color_dir / color_image_name(im.name, 1, im.yaw), big, quality=90)
                im = dataclasses.replace(im, K=S @ np.asarray(im.K), width=W, height=H)
            images.append(im)
        house.images = images
        write_house(sp.house, house)
        conf = read_conf(sp.conf)
        for c in conf.scans:
            if "_i1_" in c.color_name:
                small = next(i for i in house.images if color_image_name(i.name, 1, i.yaw) == c.color_name)
                c.K = np.asarray(small.K)
        write_conf(sp.conf, conf)


def best(fn, repeats: int) -> tuple[float, object]:
    out, t_best = None, float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best, out


def consumed_files(cfg: BuildConfig, manifest: dict) -> list[Path]:
    """Every input file a build reads: the per-scan inputs and the images listed in its cameras tables."""
    import pyarrow.dataset as ds

    files = [p for scan in manifest["scans"] for p, _ in input_files(cfg, scan).values()]
    out = Path(manifest["out"])
    images = ds.dataset(out / "cameras", partitioning="hive").to_table(columns=["image"])["image"].to_pylist()
    return files + [Path(cfg.scans) / im for im in images]


def read_all(files: list[Path]) -> int:
    return sum(len(p.read_bytes()) for p in files)


def copy_all(files: list[Path], dest: Path) -> int:
    """Read every file and write it out again into one file (the I/O of passing the bytes through)."""
    n = 0
    with open(dest, "wb") as f:
        for p in files:
            n += f.write(p.read_bytes())
    return n


def stage_times(cfg: BuildConfig, scan: str, split: str, out: Path) -> dict[str, float]:
    """Seconds of each stage of one scan (files in the page cache)."""
    paths = WorldPaths(Path(cfg.scans).parent.parent).scan(scan)
    t = {}
    t0 = time.perf_counter()
    house = read_house(paths.house)
    t["read .house"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    mesh = read_house_ply(paths.ply)
    t["read .ply"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    conf = read_conf(paths.conf)
    nodes = read_connectivity(Path(cfg.connectivity) / f"{scan}_connectivity.json")
    t["read .conf + connectivity"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    objects = object_boxes(house, mesh)
    t[f"PCA boxes ({len(objects)} objects)"] = time.perf_counter() - t0
    vps = scan_viewpoints(paths, house, conf, nodes)
    t0 = time.perf_counter()
    caster = MeshRaycaster(mesh.vertices, mesh.faces, mesh.segment_id)
    t[f"ray casting scene ({mesh.num_faces:,} faces)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    annotate(objects, vps, caster, None)
    t[f"visibility ({len(vps)} viewpoints x 6 cameras x {len(objects)} objects)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    build_scan(ScanTask(scan, split, str(out), cfg))
    t["whole scan (build_scan)"] = time.perf_counter() - t0
    return t


def box_quality(world: Path) -> None:
    """Mean / min IoU with the true boxes per class: PCA of the vertices (the paper, literally) vs the
    area-weighted surface PCA the builder uses."""
    paths = WorldPaths(world)
    rows: dict[str, list] = {}
    for scan in sorted(p.name for p in paths.scans_root.iterdir()):
        sp = paths.scan(scan)
        house, mesh = read_house(sp.house), read_house_ply(sp.ply)
        groups = faces_by_segment(mesh)
        got = object_boxes(house, mesh)
        for oid, name, box in zip(got.object_ids, got.class_names, got.boxes):
            truth = house.objects[oid].box()
            vertex = pca_box(mesh.vertices[np.unique(groups[oid])])
            rows.setdefault(name, []).append((paired_box_iou_3d(vertex[None], truth[None])[0],
                                              paired_box_iou_3d(box[None], truth[None])[0]))
    print("\nbox IoU with the true boxes (mean / min): vertex PCA vs surface PCA (the builder)")
    for name, r in sorted(rows.items()):
        a = np.array(r)
        print(f"  {name:<18} n={len(a):3d}  vertex {a[:, 0].mean():.3f} / {a[:, 0].min():.3f}   "
              f"surface {a[:, 1].mean():.3f} / {a[:, 1].min():.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", help="an existing world folder (default: synthesise one in a temp folder)")
    parser.add_argument("--houses", type=int, default=4)
    parser.add_argument("--image-size", default="320x256")
    parser.add_argument("--real-size", default="1280x1024", help="upscale the horizontal images to this size "
                        "(real JPEG sizes and K), or 'none' to build the world as generated")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.world:
            world = Path(args.world)
        else:
            w, h = parse_size(args.image_size)
            world = tmp / "world"
            t0 = time.perf_counter()
            synth_world(world, SynthConfig(houses=args.houses, width=w, height=h, r2r_paths_per_house=4,
                                           reverie_paths_per_house=2), workers=2, progress=False)
            print(f"synthesised {args.houses} houses at {args.image_size} in {time.perf_counter() - t0:.1f} s")
        if args.real_size != "none":
            t0 = time.perf_counter()
            world = Path(shutil.copytree(world, tmp / "world_real"))
            realistic_images(world, parse_size(args.real_size))
            print(f"horizontal images made {args.real_size} in {time.perf_counter() - t0:.1f} s")
        cfg = BuildConfig(scans=str((world / "v1" / "scans").resolve()), connectivity=str(world / "connectivity"),
                          splits=str(world / "splits"))
        runs = iter(range(1000))

        def build(workers: int) -> dict:
            out = tmp / f"out{next(runs)}"
            return {**run_build(cfg, RunOptions(out=str(out), workers=workers, progress=False)), "out": str(out)}

        manifest = build(1)  # warm-up: page cache, imports
        files = consumed_files(cfg, manifest)
        t_read, nbytes = best(lambda: read_all(files), args.repeats)
        t_copy, _ = best(lambda: copy_all(files, tmp / "copy.bin"), args.repeats)
        t1, _ = best(lambda: build(1), args.repeats)
        t2, _ = best(lambda: build(2), args.repeats)
        out = Path(manifest["out"])
        t_resume, _ = best(lambda: run_build(cfg, RunOptions(out=str(out), progress=False)), args.repeats)
        tot = manifest["totals"]
        n_img = sum(e["inputs"]["images"]["count"] for e in manifest["scans"].values())
        print(f"\nworld: {tot['scans_ok']} scans, {tot['viewpoints']} viewpoints, {n_img} JPEGs, {tot['boxes']} "
              f"boxes; {len(files)} input files, {nbytes / 2**20:.1f} MiB consumed")
        print(f"{'':<40} {'seconds':>10} {'MiB/s':>11} {'vs read':>8} {'vs copy':>8}")
        rows = (("read every consumed input byte", t_read), ("copy them (read + write once)", t_copy),
                ("build, 1 worker", t1), ("build, 2 workers", t2), ("rerun, all scans up to date", t_resume))
        for name, t in rows:
            print(f"{name:<40} {t:10.3f} {nbytes / t / 2**20:11.1f} {t / t_read:7.2f}x {t / t_copy:7.2f}x"
                  + (f"  ({tot['viewpoints'] / t:.1f} viewpoints/s)" if name.startswith(("build", "rerun")) else ""))
        print(f"2 workers vs 1: {t1 / t2:.2f}x faster")

        scan, entry = next(iter(manifest["scans"].items()))
        print(f"\nstages of scan {scan} (1 process):")
        for name, t in stage_times(cfg, scan, entry["split"], tmp / "stages").items():
            print(f"  {name:<62} {t * 1e3:9.1f} ms")

        tracemalloc.start()
        build(1)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        print(f"\npeak traced memory of a 1-worker build: {peak / 2**20:.1f} MiB")
        box_quality(world)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nmax RSS of this process (in-process builds hold one scan at a time): {rss:.0f} MiB")
    print(f"load average during the run: {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
