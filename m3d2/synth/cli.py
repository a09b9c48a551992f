"""``m3d2 synth --out DIR --houses N --seed S [--image-size WxH] [--workers N]``."""

from __future__ import annotations

import os
import time

from m3d2.errors import InputError
from m3d2.synth.world import PRESETS, preset_config, synth_world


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
    p.add_argument(
        "--preset",
        choices=list(PRESETS),
        default="demo",
        help="demo: 10 small houses, templated instructions (default); benchmark: 60 large houses (60-150 "
        "viewpoints, one or two storeys), R2R's path rule, generative instructions, 160x128 images",
    )
    p.add_argument("--houses", type=int, help="number of houses (preset: demo 10, benchmark 60)")
    p.add_argument("--seed", type=int, default=0, help="random seed; same seed, same bytes (default 0)")
    p.add_argument("--image-size", help="WxH of every image (preset: demo 320x256, benchmark 160x128; real 1280x1024)")
    p.add_argument("--r2r-paths", type=int, default=40, help="R2R paths per house (default 40)")
    p.add_argument("--reverie-paths", type=int, default=20, help="REVERIE paths per house (default 20)")
    p.add_argument(
        "--aug-paths",
        type=int,
        default=0,
        help="extra train-only R2R paths per train house (REVERIE: half), written to tasks/*_train_aug.json "
        "for instruction augmentation; the official splits are unchanged (default 0)",
    )
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="parallel processes")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args) -> int:
    given = {
        "seed": args.seed,
        "r2r_paths_per_house": args.r2r_paths,
        "reverie_paths_per_house": args.reverie_paths,
        "aug_paths_per_house": args.aug_paths,
    }
    if args.houses is not None:
        if args.houses < 1:
            raise InputError(f"--houses: expected at least 1, got {args.houses}")
        given["houses"] = args.houses
    if args.image_size is not None:
        given["width"], given["height"] = parse_size(args.image_size)
    cfg = preset_config(args.preset, **given)
    w, h = cfg.width, cfg.height
    t0 = time.time()
    summary = synth_world(args.out, cfg, workers=args.workers, progress=not args.quiet)
    vps = sum(hs["viewpoints"] for hs in summary["houses"])
    print(
        f"wrote {cfg.houses} houses, {vps} viewpoints, {vps * 18} images of {w}x{h} to {args.out} "
        f"in {time.time() - t0:.1f} s"
    )
    return 0
