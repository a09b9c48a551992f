"""``bsg det-table``: train, evaluate and extract every variant of a detector ablation; write the table.

    bsg det-table --table z --shards BUILD --config det_demo --out DIR [--seeds 3] [--set train.max_steps=2000]
    bsg det-table --table view-transformers --shards BUILD --depth-shards DEPTH_BUILD --config det_demo --out DIR \
        [--seeds-for BEVFormer=2 --seeds-for LSS=2]
    bsg det-table ... --tta-turns 8     # the same runs scored with test-time augmentation: DIR/<table>-tta8.*

Runs are content-addressed under DIR/runs/ and every step is resumable (:mod:`bsg.experiments.det_table`); the table is
DIR/<table>.md, DIR/<table>.json and DIR/<table>.png.
"""

from __future__ import annotations

import argparse

from bsg.det import tta as test_time
from bsg.det.config import DetConfig
from bsg.experiments.det_table import TABLES, export_table, run_table, write_table
from bsg.experiments.records import unpack
from bsg.runtime.config import load_config
from m3d2.annotations import SPLITS
from m3d2.errors import InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--table", required=True, choices=tuple(TABLES), help="which ablation")
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("--depth-shards", help="build written by 'm3d2 build --with-depth' (the bevdepth variant)")
    parser.add_argument("--config", required=True, help="base YAML config, or a shipped one (det_demo, det_paper)")
    parser.add_argument("--out", required=True, help="table folder (runs/ and the table files)")
    parser.add_argument("--seeds", type=int, default=1, help="runs per variant: train.seed, +1, ... (default 1)")
    parser.add_argument(
        "--seeds-for",
        action="append",
        default=[],
        metavar="NAME=N",
        help="runs of one variant instead of --seeds, e.g. BEVFormer=2 (repeatable)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a base config field for every variant (repeatable)",
    )
    parser.add_argument("--split", default="val_unseen", choices=SPLITS, help="split to evaluate (default val_unseen)")
    parser.add_argument(
        "--variants", nargs="+", default=(), metavar="NAME", help="only these variants (e.g. Z=2 Z=4; default all)"
    )
    test_time.add_arguments(parser)
    parser.add_argument(
        "--export",
        metavar="DIR",
        help="also copy the table into DIR, e.g. docs/, and add every run's record (config, run.json, log, eval; no "
        "checkpoints, predictions or stores) to DIR/records.tar.gz",
    )
    parser.add_argument(
        "--restore",
        metavar="ARCHIVE",
        help="first write the run records of ARCHIVE (a records.tar.gz of --export) into --out, keeping every file "
        "already there: the table is rebuilt from them without training",
    )
    parser.add_argument("--progress", action="store_true", help="show the training / prediction progress")


def parse_seeds_for(items: list[str], what: str = "variant") -> dict[str, int]:
    """``["BEVFormer=2", "Z=2=3"]`` -> ``{"BEVFormer": 2, "Z=2": 3}`` (the count follows the last ``=``); ``what``
    names the thing counted in the error (a variant here, a row in ``bsg ablate``)."""
    out = {}
    for item in items:
        name, sep, n = item.rpartition("=")
        if not sep or not name or not n.isdigit():
            raise InputError(f"--seeds-for {item}: expected NAME=N (a {what} name and a whole number)")
        out[name] = int(n)
    return out


def run(args: argparse.Namespace) -> int:
    base = load_config(DetConfig, args.config, args.set)
    if args.restore:
        written, kept = unpack(args.restore, args.out)
        print(f"--restore: wrote {written} record files into {args.out} (kept {kept} already there)")
    result, steps = run_table(
        args.table,
        base,
        args.shards,
        args.out,
        depth_shards=args.depth_shards,
        seeds=args.seeds,
        seeds_for=parse_seeds_for(args.seeds_for),
        split=args.split,
        only=tuple(args.variants),
        tta=test_time.from_args(args),
        progress=args.progress,
    )
    paths = write_table(result, args.out)
    if args.export:
        recorded = export_table(result, paths, args.out, args.export)
        print(f"exported the table and {len(recorded)} run records to {args.export}")
    print(
        f"ran: {steps.trained} trainings, {steps.predicted} predictions, {steps.evaluated} evaluations, "
        f"{steps.extracted} BEV stores; wrote {', '.join(map(str, paths))}"
    )
    return 0
