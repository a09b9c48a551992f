"""Benchmark ``m3d2 synth``: the demo world (10 houses at 320x256) against the bare ray-casting cost.

The baseline, measured in the same process, is Open3D casting the same number of rays (18 images per
viewpoint, one thread) into one of the generated houses, split ideally over the cores the workers can use:
the irreducible work of rendering. The ratio says how much everything else (layout, shading, JPEG/PNG
encoding, the navigation graph, bounding boxes, tasks) costs on top. Then the renderer alone (shading,
depth conversion and both encoders, one thread) against casting the same rays, in CPU seconds (so that other
load on a shared machine counts less; both take the best of a few rounds).

    python bench/bench_synth.py [--houses 10] [--size 320x256] [--workers 2] [--full-size]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import tempfile
import time

import numpy as np
import open3d as o3d

from m3d2.io.images import encode_depth, encode_jpeg
from m3d2.synth.layout import generate_layout
from m3d2.synth.render import Renderer, assemble
from m3d2.synth.rig import panorama_rig, pixel_rays, sample_intrinsics
from m3d2.synth.world import SynthConfig, synth_world


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:  # no /proc/cpuinfo (not Linux)
        return platform.processor() or platform.machine()
    return platform.processor() or platform.machine()


def sample_views(width: int, height: int, viewpoints: int = 4):
    """A generated house and the rigs of a few of its viewpoints."""
    rng = np.random.default_rng(0)
    layout = generate_layout(rng)
    renderer = Renderer(assemble(layout.objects), nthreads=1)
    Ks = sample_intrinsics(rng, width, height)
    step = max(1, len(layout.viewpoints) // viewpoints)
    rigs = [panorama_rig(rng, c, Ks)[1] for c in layout.viewpoints[::step][:viewpoints]]
    return renderer, rigs


def cast_vs_render(width: int, height: int, rounds: int = 3) -> tuple[float, float]:
    """CPU seconds per viewpoint (18 images, one thread, best of ``rounds``): bare ray casting, and the
    renderer (cast + shading + depth conversion + JPEG and PNG encoding, no file writes)."""
    renderer, rigs = sample_views(width, height)
    rays = [[o3d.core.Tensor(pixel_rays(c.K, c.cam_to_world, width, height)) for c in cams] for cams in rigs]
    n = width * height
    ids, pts = np.empty(n, np.int32), np.empty((3, n), np.float32)
    cast, render = [], []
    for _ in range(rounds):
        t0 = time.process_time()
        for view in rays:
            for r in view:
                renderer.scene.cast_rays(r, nthreads=1)
        cast.append(time.process_time() - t0)
        t0 = time.process_time()
        for cams in rigs:
            for c in cams:
                rgb, depth = renderer.render_view(c.K, c.cam_to_world, width, height, ids, pts)
                encode_jpeg(rgb, 90)
                encode_depth(depth)
        render.append(time.process_time() - t0)
    return min(cast) / len(rigs), min(render) / len(rigs)


def peak_mb(who=resource.RUSAGE_SELF) -> float:
    """Peak resident memory (MB) of this process, or of its largest waited-for child (``RUSAGE_CHILDREN``)."""
    return resource.getrusage(who).ru_maxrss / 1024


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and its waited-for children."""
    return sum(
        getattr(resource.getrusage(who), f)
        for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
        for f in ("ru_utime", "ru_stime")
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--houses", type=int, default=10)
    ap.add_argument("--size", default="320x256")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--full-size", action="store_true", help="also time one house at 1280x1024")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    cores = os.cpu_count() or 1
    print(f"CPU {cpu_model()}, {cores} cores, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        c0, t0 = cpu_seconds(), time.perf_counter()
        summary = synth_world(
            tmp, SynthConfig(houses=args.houses, width=w, height=h), workers=args.workers, progress=False
        )
        total, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    synth_peak = max(peak_mb(), peak_mb(resource.RUSAGE_CHILDREN))  # before the in-process measurements below
    vps = sum(hs["viewpoints"] for hs in summary["houses"])
    cast_vp, render_vp = cast_vs_render(w, h)
    base = cast_vp * vps / min(max(args.workers, 1), cores)
    print(f"synth {args.houses} houses, {vps} viewpoints, {18 * vps} images at {w}x{h}, {args.workers} workers")
    print(f"  total            {total:8.1f} s   ({total / vps * 1000:.0f} ms per viewpoint; {cpu:.1f} CPU s)")
    print(
        f"  ray-cast only    {base:8.1f} s   (same rays, one thread per worker, ideal split over "
        f"{min(max(args.workers, 1), cores)} cores)"
    )
    print(f"  ratio            {total / base:8.2f} x the bare ray casting")
    print(f"  CPU ratio        {cpu / (cast_vp * vps):8.2f} x its CPU seconds (less sensitive to other load)")
    print(
        f"  renderer         {render_vp * 1000:8.0f} ms   CPU per viewpoint (cast + shade + encode, one thread) vs "
        f"{cast_vp * 1000:.0f} ms casting: {render_vp / cast_vp:.2f} x"
    )
    print(f"  peak memory      {synth_peak:8.0f} MB (largest process of the synth run)")
    if args.full_size:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = synth_world(
                tmp,
                SynthConfig(houses=1, width=1280, height=1024, r2r_paths_per_house=5, reverie_paths_per_house=3),
                workers=1,
                progress=False,
            )
            t = time.perf_counter() - t0
        n = s["houses"][0]["viewpoints"]
        print(f"  full size        {t:8.1f} s for 1 house, {n} viewpoints at 1280x1024 ({t / n:.2f} s per viewpoint)")
        print(f"  peak memory      {peak_mb():8.0f} MB (this process, after the full-size house)")


if __name__ == "__main__":
    main()
