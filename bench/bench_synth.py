"""Benchmark ``m3d2 synth``: the demo world (10 houses at 320x256) against the bare ray-casting cost.

The baseline, run in the same process, is Open3D casting the same number of rays (18 images per
viewpoint) into one of the generated houses: the irreducible work of rendering. The ratio says how much
everything else (layout, shading, JPEG/PNG encoding, the navigation graph, tasks) costs on top.

    python bench/bench_synth.py [--houses 10] [--size 320x256] [--workers 2] [--full-size]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time

import numpy as np

from m3d2.synth.layout import generate_layout
from m3d2.synth.render import Renderer, assemble
from m3d2.synth.rig import panorama_rig, sample_intrinsics
from m3d2.synth.world import SynthConfig, synth_world


def raycast_baseline(num_viewpoints: int, width: int, height: int) -> float:
    """Seconds to cast 18 * W * H rays per viewpoint into one generated house."""
    rng = np.random.default_rng(0)
    layout = generate_layout(rng)
    renderer = Renderer(assemble(layout.objects))
    Ks = sample_intrinsics(rng, width, height)
    from m3d2.synth.rig import pixel_rays

    _, cams = panorama_rig(rng, layout.viewpoints[0], Ks)
    rays = [pixel_rays(c.K, c.cam_to_world, width, height) for c in cams]
    t0 = time.perf_counter()
    reps = 3
    for _ in range(reps):
        for r in rays:
            renderer.cast(r)
    per_view = (time.perf_counter() - t0) / reps
    return per_view * num_viewpoints


def peak_mb() -> float:
    self_ = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(self_, kids) / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--houses", type=int, default=10)
    ap.add_argument("--size", default="320x256")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--full-size", action="store_true", help="also time one house at 1280x1024")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = synth_world(tmp, SynthConfig(houses=args.houses, width=w, height=h), workers=args.workers,
                              progress=False)
        total = time.perf_counter() - t0
    vps = sum(hs["viewpoints"] for hs in summary["houses"])
    base = raycast_baseline(vps, w, h) / args.workers
    print(f"synth {args.houses} houses, {vps} viewpoints, {18 * vps} images at {w}x{h}, {args.workers} workers")
    print(f"  total            {total:8.1f} s   ({total / vps * 1000:.0f} ms per viewpoint)")
    print(f"  ray-cast only    {base:8.1f} s   (same rays, ideal split over the workers)")
    print(f"  ratio            {total / base:8.2f} x the bare ray casting")
    print(f"  peak memory      {peak_mb():8.0f} MB (largest process)")
    if args.full_size:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = synth_world(tmp, SynthConfig(houses=1, width=1280, height=1024, r2r_paths_per_house=5,
                                             reverie_paths_per_house=3), workers=1, progress=False)
            t = time.perf_counter() - t0
        n = s["houses"][0]["viewpoints"]
        print(f"  full size        {t:8.1f} s for 1 house, {n} viewpoints at 1280x1024 ({t / n:.2f} s per viewpoint)")


if __name__ == "__main__":
    main()
