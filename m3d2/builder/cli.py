"""``m3d2 build --scans DIR --out DIR [...]``: build (or resume) the Matterport3D^2 shards and print the report."""

from __future__ import annotations

import os

from m3d2.builder.boxes import BOX_SOURCES
from m3d2.builder.config import EXECUTORS, build_config
from m3d2.builder.runner import run_build
from m3d2.shards.stats import compute_stats, format_skips, format_table


def add_arguments(p) -> None:
    p.add_argument("--scans", required=True, help="Matterport3D v1/scans folder (real or from 'm3d2 synth')")
    p.add_argument("--connectivity", help="folder of <scan>_connectivity.json (default: <scans>/../../connectivity "
                   "if it exists); viewpoints = its included nodes, else every .house panorama")
    p.add_argument("--splits", help="folder of <split>.txt scan lists (default: <scans>/../../splits if it exists, "
                   "else the official lists in annotations/splits)")
    p.add_argument("--out", required=True, help="build folder to write (or resume)")
    p.add_argument("--scan-ids", nargs="+", metavar="SCAN", help="build only these scans")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="parallel scans (processes)")
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local processes, or ray (a cluster if RAY_ADDRESS is set, else local Ray)")
    p.add_argument("--box-source", choices=BOX_SOURCES, default="pca",
                   help="pca: PCA of the object's mesh vertices (the paper); house: the .house O-line box")
    p.add_argument("--max-distance", type=float, help="drop boxes whose centre is farther (metres) from the "
                   "panorama centre (default: no limit)")
    p.add_argument("--min-vertices", type=int, default=4, help="objects with fewer mesh vertices get no box")
    p.add_argument("--min-extent", type=float, default=0.01, help="objects with an extent below this (metres) "
                   "get no box")
    p.add_argument("--with-depth", action="store_true", help="also store each camera's depth PNG (16-bit, 0.25 mm "
                   "units) byte for byte: in the depth table (OUT/depth/split=<split>/<scan>.parquet) and on the MCAP "
                   "topics /camera/i1_<k>/depth; the build grows by up to twice the bytes of those PNGs (the MCAP "
                   "holds them as they are, the table zstd-compressed)")
    p.add_argument("--verify-images", action="store_true", help="decode every JPEG (and depth PNG with --with-depth; "
                   "also of scans already built) instead of reading only its header: catches truncated or "
                   "undecodable images; about 20 ms per 1280x1024 image, so off by default")
    p.add_argument("--overwrite", action="store_true", help="delete an existing build in --out and rebuild")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args) -> int:
    cfg, options = build_config(args)
    manifest = run_build(cfg, options)
    done = manifest["run"]
    print(f"\nbuild {options.out}: {len(done['built'])} scans built, {len(done['reused'])} up to date, "
          f"{len(done['failed'])} failed")
    if manifest["totals"]["scans_ok"]:
        print(format_table(compute_stats(options.out)))
    print(format_skips(manifest))
    return 0 if manifest["complete"] else 1
