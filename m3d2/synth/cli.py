"""``m3d2 synth --out DIR --houses N --seed S [--image-size WxH] [--workers N]``."""

from __future__ import annotations

import os
import time

from m3d2.errors import InputError
from m3d2.synth.world import SynthConfig, synth_world


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as e:
        raise InputError(f"--image-size: expected WIDTHxHEIGHT such as 320x256, got {text!r}") from e
    if w < 16 or h < 16:
        raise InputError(f"--image-size: expected at least 16x16, got {text!r}")
    return w, h


def add_arguments(p) -> None:
    p.add_argument("--out", required=True, help="world folder to write (v1/scans, connectivity, tasks, splits)")
    p.add_argument("--houses", type=int, default=10, help="number of houses (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed; same seed, same bytes (default 0)")
    p.add_argument("--image-size", default="320x256", help="WxH of every image (real data: 1280x1024)")
    p.add_argument("--r2r-paths", type=int, default=40, help="R2R paths per house (default 40)")
    p.add_argument("--reverie-paths", type=int, default=20, help="REVERIE paths per house (default 20)")
    p.add_argument("--aug-paths", type=int, default=0,
                   help="extra train-only R2R paths per train house (REVERIE: half), written to tasks/*_train_aug.json "
                        "for instruction augmentation; the official splits are unchanged (default 0)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="parallel processes")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args) -> int:
    w, h = parse_size(args.image_size)
    if args.houses < 1:
        raise InputError(f"--houses: expected at least 1, got {args.houses}")
    cfg = SynthConfig(
        houses=args.houses,
        seed=args.seed,
        width=w,
        height=h,
        r2r_paths_per_house=args.r2r_paths,
        reverie_paths_per_house=args.reverie_paths,
        aug_paths_per_house=args.aug_paths,
    )
    t0 = time.time()
    summary = synth_world(args.out, cfg, workers=args.workers, progress=not args.quiet)
    vps = sum(hs["viewpoints"] for hs in summary["houses"])
    print(
        f"wrote {args.houses} houses, {vps} viewpoints, {vps * 18} images of {w}x{h} to {args.out} "
        f"in {time.time() - t0:.1f} s"
    )
    return 0
