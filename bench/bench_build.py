"""Benchmark ``m3d2 build`` on a procedural world: throughput against reading the input bytes, 1 vs 2 workers,
the cost of each stage of one scan, peak memory, and the box quality of vertex vs surface PCA.

Baselines: reading every byte the build consumes (``.house``, ``.ply``, ``.conf``, connectivity and the six
horizontal JPEGs of every viewpoint) with the files in the page cache, and copying those bytes once (read +
write: the floor of any builder that passes the JPEGs through into its own files). The six horizontal images
of every panorama are first upscaled to the real 1280 x 1024 (with noise, so the JPEGs have real sizes,
~0.3 MB) and their K scaled to match, so the byte volume per viewpoint is that of Matterport3D (meshes and
object counts stay those of the generator). Each timing is the best of ``--repeats`` runs.

The same rows are measured on a world of ``--realsize`` real-size houses (:mod:`realsize`: about 120-150
panoramas on two levels, >= 1.5 M faces, ~400 objects, all 18 images 1280 x 1024, cached under ``--cache``) and
printed beside the small world's: throughput against copying, 1 vs 2 workers, the peak RSS of every build
process (a fresh ``m3d2 build`` per measurement, sampled from /proc) for one scan and for the whole world, and
the time of every stage of one scan. Usage::

    .venv/bin/python bench/bench_build.py [--houses 4] [--image-size 320x256] [--world DIR] [--repeats 2]
        [--real-size 1280x1024 | none] [--realsize 3 | 0] [--cache /tmp/bench15] [--skip-small]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import psutil
from realsize import DEFAULT_CACHE, RealSizeConfig, house_summaries, realsize_world

from m3d2.builder.boxes import object_boxes, pca_box
from m3d2.builder.config import BuildConfig, RunOptions
from m3d2.builder.runner import run_build
from m3d2.builder.scan import annotate, build_scan, check_mesh_objects, write_mcap
from m3d2.builder.tables import boxes_table, cameras_table, objects_table, parquet_bytes, viewpoints_table
from m3d2.builder.task import ScanTask, connectivity_path, input_files
from m3d2.builder.viewpoints import scan_viewpoints
from m3d2.builder.visibility import MeshRaycaster
from m3d2.eval.iou import paired_box_iou_3d
from m3d2.io.conf import read_conf, write_conf
from m3d2.io.connectivity import read_connectivity
from m3d2.io.house import read_house, write_house
from m3d2.io.images import color_image_name, image_header, read_color, write_color
from m3d2.io.layout import ScanPaths, WorldPaths
from m3d2.io.ply import faces_by_segment, read_house_ply
from m3d2.shards.fingerprint import file_record, sha256_bytes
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
    """Seconds of each step of one scan in :func:`m3d2.builder.scan.build_scan`'s order (files in the page cache),
    and the whole scan built by it. Keys name the stage (sizes in brackets)."""
    paths = ScanPaths(Path(cfg.scans), scan)
    t: dict[str, float] = {}

    def timed(name: str, fn):
        t0 = time.perf_counter()
        value = fn()
        t[name] = time.perf_counter() - t0
        return value

    files = input_files(cfg, scan)
    timed("checks: sha256 of .house/.ply/.conf/connectivity", lambda: [file_record(p, r) for p, r in files.values()])
    nodes = timed("read connectivity", lambda: read_connectivity(connectivity_path(cfg, scan)))
    house = timed("read .house", lambda: read_house(paths.house))
    mesh = timed("read .ply", lambda: read_house_ply(paths.ply))
    conf = timed("read .conf", lambda: read_conf(paths.conf))
    timed("checks: mesh segment ids", lambda: check_mesh_objects(house, mesh, paths.ply, paths.house))
    objects = timed("PCA boxes", lambda: object_boxes(house, mesh))
    vps = timed("viewpoints and cameras", lambda: scan_viewpoints(paths, house, conf, nodes))
    caster = timed(
        f"ray casting scene ({mesh.num_faces / 1e6:.2f} M faces)",
        lambda: MeshRaycaster(mesh.vertices, mesh.faces, mesh.segment_id),
    )
    # Open3D builds the scene's BVH at its first cast: one ray here times the build apart from the visibility rays
    timed("ray casting BVH build (first cast)", lambda: caster.first_hit(np.zeros((1, 3)), np.array([[0.0, 0, 1]])))
    visible, annotated = timed(
        f"visibility rays ({len(vps)} vp x 6 cams x {len(objects)} objects)",
        lambda: annotate(objects, vps, caster, None),
    )
    root = Path(cfg.scans)
    images = [root / im for row in vps.images for im in row]
    jpegs = timed(f"read {len(images)} JPEGs", lambda: [p.read_bytes() for p in images])
    timed("checks: JPEG headers", lambda: [image_header(p, j) for p, j in zip(images, jpegs)])
    timed("checks: sha256 of the JPEGs", lambda: [sha256_bytes(j) for j in jpegs])
    n_jpeg = sum(map(len, jpegs))
    mcap = out / "stage.mcap"
    out.mkdir(parents=True, exist_ok=True)
    timed(
        f"MCAP, whole (reads and checks above included, {n_jpeg / 2**20:.0f} MiB of JPEGs)",
        lambda: write_mcap(mcap, root, objects, vps, visible, annotated),
    )
    num_boxes = annotated.sum(axis=1)
    sizes, digests = [0] * len(images), ["0" * 64] * len(images)
    tables = timed(
        "Parquet tables (arrow)",
        lambda: [
            viewpoints_table(scan, vps, num_boxes),
            cameras_table(scan, vps, sizes, digests),
            boxes_table(scan, vps, objects, visible, annotated),
            objects_table(scan, objects),
        ],
    )
    timed(
        f"Parquet bytes ({int(num_boxes.sum())} box rows) + sha256",
        lambda: [sha256_bytes(parquet_bytes(tb)) for tb in tables],
    )
    t["whole scan (build_scan)"] = best(lambda: build_scan(ScanTask(scan, split, str(out / "scan"), cfg)), 1)[0]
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
            rows.setdefault(name, []).append(
                (paired_box_iou_3d(vertex[None], truth[None])[0], paired_box_iou_3d(box[None], truth[None])[0])
            )
    print("\nbox IoU with the true boxes (mean / min): vertex PCA vs surface PCA (the builder)")
    for name, r in sorted(rows.items()):
        a = np.array(r)
        print(
            f"  {name:<18} n={len(a):3d}  vertex {a[:, 0].mean():.3f} / {a[:, 0].min():.3f}   "
            f"surface {a[:, 1].mean():.3f} / {a[:, 1].min():.3f}"
        )


def peak_rss_build(cfg: BuildConfig, out: Path, workers: int, scan_ids: tuple[str, ...] | None = None) -> dict:
    """Run ``m3d2 build`` in a fresh process and sample (every 50 ms) the peak RSS (VmHWM) and the CPU time of it
    and of every process it starts. Returns ``seconds`` (wall), ``cpu`` (CPU seconds of all of them, the last
    50 ms of each may be missed), ``main`` and ``workers`` (MiB: the build process, the largest pool worker)."""
    cmd = [sys.executable, "-m", "m3d2", "build", "--scans", cfg.scans, "--connectivity", cfg.connectivity]
    cmd += ["--splits", cfg.splits, "--out", str(out), "--workers", str(workers), "--quiet"]
    cmd += ["--scan-ids", *scan_ids] if scan_ids else []
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    root, peaks, cpu = psutil.Process(proc.pid), {}, {}
    while proc.poll() is None:
        try:
            family = [root, *root.children(recursive=True)]
        except psutil.NoSuchProcess:
            break
        for p in family:
            try:
                times = p.cpu_times()
                cpu[p.pid] = times.user + times.system
                for line in open(f"/proc/{p.pid}/status"):
                    if line.startswith("VmHWM:"):
                        peaks[p.pid] = max(peaks.get(p.pid, 0), int(line.split()[1]) / 1024)
            except (OSError, psutil.Error):
                continue  # the process ended between the listing and the read
        time.sleep(0.05)
    seconds = time.perf_counter() - t0
    if proc.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode})")
    others = [v for k, v in peaks.items() if k != proc.pid]
    return {
        "seconds": seconds,
        "cpu": sum(cpu.values()),
        "main": peaks.get(proc.pid, 0.0),
        "workers": max(others, default=0.0),
    }


@dataclasses.dataclass
class WorldResult:
    """Everything measured on one world (times in seconds, sizes in MiB)."""

    label: str
    summary: str
    mib: float
    rows: dict
    stages: dict
    rss: dict


def measure(label: str, world: Path, tmp: Path, repeats: int) -> WorldResult:
    """Build ``world`` with 1 and 2 workers and resume it; the baselines; peak RSS; the stages of one scan."""
    cfg = BuildConfig(
        scans=str((world / "v1" / "scans").resolve()),
        connectivity=str(world / "connectivity"),
        splits=str(world / "splits"),
    )
    runs = iter(range(1000))

    def build(workers: int, keep: bool = False) -> dict:
        out = tmp / f"{label}-out{next(runs)}"
        manifest = {**run_build(cfg, RunOptions(out=str(out), workers=workers, progress=False)), "out": str(out)}
        if not keep:
            shutil.rmtree(out)
        return manifest

    manifest = build(1, keep=True)  # warm-up: page cache, imports
    files = consumed_files(cfg, manifest)
    t_read, nbytes = best(lambda: read_all(files), repeats)
    t_copy, _ = best(lambda: copy_all(files, tmp / "copy.bin"), repeats)
    (tmp / "copy.bin").unlink()
    t1, _ = best(lambda: build(1), repeats)
    t2, _ = best(lambda: build(2), repeats)
    out = Path(manifest["out"])
    t_resume, _ = best(lambda: run_build(cfg, RunOptions(out=str(out), progress=False)), repeats)
    tot = manifest["totals"]
    n_img = sum(e["inputs"]["images"]["count"] for e in manifest["scans"].values())
    summary = (
        f"{tot['scans_ok']} scans, {tot['viewpoints']} viewpoints, {n_img} JPEGs, {tot['boxes']} boxes; "
        f"{len(files)} input files, {nbytes / 2**20:.1f} MiB consumed"
    )
    rows = {
        "read every consumed input byte": t_read,
        "copy them (read + write once)": t_copy,
        "build, 1 worker": t1,
        "build, 2 workers": t2,
        "rerun, all scans up to date": t_resume,
    }
    scan, entry = next(iter(manifest["scans"].items()))
    shutil.rmtree(out)
    stages = stage_times(cfg, scan, entry["split"], tmp / f"{label}-stages")
    shutil.rmtree(tmp / f"{label}-stages")
    rss = {}
    for name, workers, ids in (
        ("1 worker, 1 scan", 1, (scan,)),
        ("1 worker, all scans", 1, None),
        ("2 workers, 2 scans (1 per worker)", 2, tuple(sorted(manifest["scans"])[:2])),
        ("2 workers, all scans", 2, None),
    ):
        r = peak_rss_build(cfg, tmp / f"{label}-rss", workers, ids)
        shutil.rmtree(tmp / f"{label}-rss")
        rss[name] = (r["main"] if workers == 1 else r["workers"], r["seconds"], r["cpu"])
    return WorldResult(label, summary, nbytes / 2**20, rows, stages, rss)


def report(results: list[WorldResult]) -> None:
    """The measured tables, one column group per world."""
    for r in results:
        print(f"{r.label} world: {r.summary}")
    head = "".join(f" | {r.label:>12} {'vs copy':>8}" for r in results)
    print(f"\n{'seconds (best of the repeats)':<36}{head}")
    for name in results[0].rows:
        cells = "".join(
            f" | {r.rows[name]:12.3f} {r.rows[name] / r.rows['copy them (read + write once)']:7.2f}x" for r in results
        )
        print(f"{name:<36}{cells}")
    cells = "".join(f" | {r.rows['build, 1 worker'] / r.rows['build, 2 workers']:11.2f}x {'':>8}" for r in results)
    print(f"{'2 workers vs 1 (goal >= 1.7x)':<36}{cells}")
    cells = "".join(f" | {r.mib / r.rows['build, 1 worker']:12.1f} {'':>8}" for r in results)
    print(f"{'build MiB/s, 1 worker':<36}{cells}")
    print(
        f"\n{'fresh m3d2 build process':<36}"
        + "".join(f" | {r.label + ' MiB':>14} {'wall s':>7} {'CPU s':>7}" for r in results)
    )
    print("(peak RSS of the process holding the scans: the build itself with 1 worker, the largest pool worker")
    print(" with 2; wall and CPU seconds of all its processes, imports and the pool start included)")
    for name in results[0].rss:
        print(
            f"{name:<36}"
            + "".join(f" | {r.rss[name][0]:14.0f} {r.rss[name][1]:7.1f} {r.rss[name][2]:7.1f}" for r in results)
        )
    for r in results:
        total = r.stages["whole scan (build_scan)"]
        print(f"\nstages of one {r.label} scan (1 process), ms and share of the whole scan:")
        for name, t in r.stages.items():
            print(f"  {name:<78} {t * 1e3:9.1f} ms {100 * t / total:5.1f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", help="an existing world folder (default: synthesise one in a temp folder)")
    parser.add_argument("--houses", type=int, default=4)
    parser.add_argument("--image-size", default="320x256")
    parser.add_argument(
        "--real-size",
        default="1280x1024",
        help="upscale the horizontal images to this size "
        "(real JPEG sizes and K), or 'none' to build the world as generated",
    )
    parser.add_argument("--realsize", type=int, default=4, help="real-size scans of the second world (0: none)")
    parser.add_argument(
        "--distinct",
        type=int,
        default=1,
        help="distinct generated houses among them (the "
        "others repeat them under their own scan ids; a house takes ~15 min to generate)",
    )
    parser.add_argument("--cache", default=DEFAULT_CACHE, help="folder that caches the real-size houses")
    parser.add_argument("--skip-small", action="store_true", help="measure only the real-size world")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    print(
        f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average at the start "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )
    results = []
    with tempfile.TemporaryDirectory(dir=args.cache if Path(args.cache).is_dir() else None) as tmp:
        tmp = Path(tmp)
        if not args.skip_small:
            if args.world:
                world = Path(args.world)
            else:
                w, h = parse_size(args.image_size)
                world = tmp / "world"
                t0 = time.perf_counter()
                synth_world(
                    world,
                    SynthConfig(
                        houses=args.houses, width=w, height=h, r2r_paths_per_house=4, reverie_paths_per_house=2
                    ),
                    workers=2,
                    progress=False,
                )
                print(f"synthesised {args.houses} houses at {args.image_size} in {time.perf_counter() - t0:.1f} s")
            if args.real_size != "none":
                t0 = time.perf_counter()
                world = Path(shutil.copytree(world, tmp / "world_real"))
                realistic_images(world, parse_size(args.real_size))
                print(f"horizontal images made {args.real_size} in {time.perf_counter() - t0:.1f} s")
            results.append(measure("small", world, tmp, args.repeats))
            box_quality(world)
        if args.realsize:
            t0 = time.perf_counter()
            world = realsize_world(args.realsize, RealSizeConfig(), args.cache, distinct=args.distinct)
            for scan, h in house_summaries(world).items():
                print(
                    f"real-size scan {scan} (house {h['scan']}): {h['viewpoints']} panoramas ({h['included']} "
                    f"included), {h['objects']} objects, {h['faces']:,} faces, {h['levels']} levels"
                )
            print(f"real-size world ready in {time.perf_counter() - t0:.1f} s (cached under {args.cache})")
            results.append(measure("real-size", world, tmp, args.repeats))
    print()
    report(results)
    print(
        f"\nCPU: {cpu_model()}; load average at the end {' '.join(f'{x:.1f}' for x in os.getloadavg())} "
        f"on {os.cpu_count()} cores"
    )


def cpu_model() -> str:
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown CPU"


if __name__ == "__main__":
    main()
