"""``bsg ablate``: the paper's navigation ablation tables, every row trained, run and scored per seed.

    bsg ablate --table components --seeds 3 --budget small --dataset r2r --data WORLD --bev BEV --pano PANO \
        --shards BUILD --out ablate/                                   # + --objects OBJ on REVERIE
    bsg ablate --table components --rows "basic agent" "full model" "BSG branch only" --seeds 3 \
        --seeds-for "BSG branch only=1" ...                            # three seeds where the comparison needs them
    bsg ablate --table neighbourhood|bev-update|decision ... --out ablate/ [--jobs 2] [--set train.max_steps=200]
    bsg ablate --table z|targets --shards BUILD ... --out ablate/      # retrain the detector per variant
    bsg ablate --table bev-models --shards BUILD --depth-shards BUILD_DEPTH ... --out ablate/
    bsg ablate --table z --det-shards BIG_BUILD --shards BUILD ...    # detectors of a larger world, stores over BUILD
    bsg ablate --table decision --budget paper ... --out ablate_gpu/ --dry-run   # write the configs only
    bsg ablate --table pretraining ... --objects OBJ --out ablate/     # from scratch vs finetuned from bsg pretrain
    bsg ablate --table bev-stores --bev-store "global=BEV1" --bev-store "deformable=BEV2" --shards BUILD ...
                                                                       # the full model on given stores
    bsg ablate --table components ... --out ablate/ --export docs/t/  # + the table and its runs' records.tar.gz
    bsg ablate --table components ... --out fresh/ --restore docs/t/records.tar.gz --adopt   # rebuilt, not retrained

``--budget small``: ``nav_demo`` (and ``det_demo`` for the detector rows, ``pretrain_demo`` for the pretrained one);
``--budget paper``: ``nav_paper`` / ``det_paper`` / ``pretrain_paper``, the same code. Runs are content-addressed
under DIR/runs/ (DIR/det/ for detectors, DIR/pretrain/ for pretraining) and every step is resumable
(:mod:`bsg.experiments`); the table is DIR/<table>.md, DIR/<table>.json and DIR/<table>.png.
"""

from __future__ import annotations

import argparse

from bsg.det.config import DetConfig
from bsg.experiments.ablation import run_ablation
from bsg.experiments.det_table_cli import parse_seeds_for
from bsg.experiments.plan import BUDGETS, DATASETS, TABLES
from bsg.experiments.records import unpack
from bsg.experiments.report import export_records, write_table
from bsg.experiments.runs import EXECUTORS
from bsg.nav.data import INSTRUCTION_MODES
from bsg.navigator.config import NavConfig
from bsg.navigator.pretrain_config import PretrainConfig
from bsg.runtime.config import load_config
from m3d2.annotations import SPLITS
from m3d2.errors import InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``bsg ablate``, in the order ``--help`` lists them."""
    _add_table_arguments(parser)
    _add_input_arguments(parser)
    _add_run_arguments(parser)
    _add_output_arguments(parser)


def _add_table_arguments(parser: argparse.ArgumentParser) -> None:
    """Which table, how many navigator runs per row, at which budget."""
    parser.add_argument("--table", required=True, help=f"which ablation: {', '.join(TABLES)}")
    parser.add_argument("--seeds", type=int, default=3, help="navigator runs per row: train.seed, +1, ... (default 3)")
    parser.add_argument(
        "--seeds-for",
        action="append",
        default=[],
        metavar="ROW=N",
        help="runs of one row instead of --seeds, e.g. 'BSG branch only=1' (repeatable)",
    )
    parser.add_argument(
        "--budget",
        default="small",
        choices=tuple(BUDGETS),
        help="small: nav_demo / det_demo (CPU); paper: nav_paper / det_paper (default small)",
    )


def _add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """The world and the stores and builds the rows read."""
    parser.add_argument("--dataset", required=True, help=f"{' or '.join(DATASETS)}")
    parser.add_argument("--data", required=True, help="world folder holding connectivity/ and tasks/ (m3d2 synth)")
    parser.add_argument("--bev", help="BEV store ('bsg extract-bev'): the navigator tables' BSG branch")
    parser.add_argument(
        "--bev-store",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="--table bev-stores: one row per store, the full model on it (repeatable; with --shards each store's "
        "detector is scored on the same split)",
    )
    parser.add_argument("--pano", help="panoramic store ('bsg extract-pano') or a DUET .hdf5 file")
    parser.add_argument("--objects", help="object store ('bsg extract-objects'); required on REVERIE (RGS)")
    parser.add_argument("--shards", help="'m3d2 build' folder: the w/o detection row and the detector tables")
    parser.add_argument(
        "--depth-shards",
        help="'m3d2 build --with-depth' folder: the bev-models table's BEVDepth (of the --det-shards world, if given)",
    )
    parser.add_argument(
        "--det-shards",
        help="detector tables: train the detectors on this build (a larger world) instead of --shards; each is "
        "then scored on --split of --shards and its BEV store extracted over --shards, which the navigator reads",
    )


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The base configs and their overrides, the table folder, how many runs side by side."""
    parser.add_argument("--config", help="navigator base config instead of the budget's (a YAML file or a name)")
    parser.add_argument("--det-config", help="detector base config instead of the budget's (det_demo, det_paper)")
    parser.add_argument("--out", required=True, help="table folder (runs/, det/ and the table files)")
    parser.add_argument("--jobs", type=int, default=1, help="navigator runs side by side, one thread each (default 1)")
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local: this machine's processes (--jobs); ray: each pending navigator run a Ray task of one CPU, on the "
        "cluster at RAY_ADDRESS if set, else a local Ray of --jobs CPUs (default local)",
    )
    parser.add_argument(
        "--det-seeds",
        type=int,
        default=1,
        help="detector runs per variant; navigator seed i reads detector seed i mod N (default 1)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a navigator config field for every row (repeatable)",
    )
    parser.add_argument(
        "--pretrain-config",
        help="pretraining base config of the pretrained rows instead of the budget's (pretrain_demo, pretrain_paper)",
    )
    parser.add_argument(
        "--pretrain-set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a pretraining config field (repeatable; model and policy always follow the navigator's)",
    )
    parser.add_argument(
        "--pretrain-seeds",
        type=int,
        default=1,
        help="pretraining runs; navigator seed i starts from pretraining seed i mod N (default 1)",
    )
    parser.add_argument(
        "--det-set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a detector config field for every detector (repeatable)",
    )


def _add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """Which rows, split and instructions to score, and what to do besides running (plan, restore, adopt, export)."""
    parser.add_argument(
        "--rows",
        nargs="+",
        default=(),
        metavar="NAME",
        help="only these rows (default all, but a detector table's probes, its variants the paper has no row of, "
        "run only when named)",
    )
    parser.add_argument("--split", default="val_unseen", choices=SPLITS, help="split to score (default val_unseen)")
    parser.add_argument(
        "--instructions",
        default="given",
        choices=INSTRUCTION_MODES,
        help="shuffled: score the finished runs with every episode reading another path's instructions (the "
        "vision-only probe; writes <table>[-<split>]-shuffled.*)",
    )
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="print the plan and write DIR/configs/<key>.yaml (e.g. for a GPU machine); run nothing",
    )
    parser.add_argument(
        "--adopt",
        action="store_true",
        help="a run not finished takes over a finished record in DIR of the same config, dataset and world whose "
        "stores have the same identity but other bytes (committed records on a machine whose regenerated stores "
        "differ in the last bits); the table marks them",
    )
    parser.add_argument(
        "--export",
        metavar="DIR",
        help="also copy the table into DIR, e.g. docs/, and add every run's record (no checkpoints) to "
        "DIR/records.tar.gz; restored into a table folder (--restore), those runs count as finished",
    )
    parser.add_argument(
        "--restore",
        metavar="ARCHIVE",
        help="first write the run records of ARCHIVE (a records.tar.gz of --export) into --out, keeping every file "
        "already there (also with --dry-run); with --adopt, records of stores regenerated elsewhere are taken over",
    )
    parser.add_argument("--progress", action="store_true", help="show the training progress")


def parse_bev_stores(items: list[str]) -> dict[str, str]:
    """``["global=bench/bev_store", ...]`` -> ``{"global": "bench/bev_store", ...}`` in order (the name before the
    first ``=``)."""
    out = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise InputError(f"--bev-store {item}: expected NAME=PATH (a row name and a BEV store folder)")
        if name in out:
            raise InputError(f"--bev-store {item}: row name {name!r} given twice")
        out[name] = path
    return out


def run(args: argparse.Namespace) -> int:
    if args.table not in TABLES:
        raise InputError(f"--table {args.table}: unknown (choose from {', '.join(TABLES)})")
    nav_name, det_name, pre_name = BUDGETS[args.budget]
    base = load_config(NavConfig, args.config or nav_name, args.set)
    det_base = None
    if args.shards or args.det_config or args.det_set:
        det_base = load_config(DetConfig, args.det_config or det_name, args.det_set)
    pre_base = None
    if args.table == "pretraining" or args.pretrain_config or args.pretrain_set:
        pre_base = load_config(PretrainConfig, args.pretrain_config or pre_name, args.pretrain_set)
    if args.restore:
        written, kept = unpack(args.restore, args.out)
        print(f"--restore: wrote {written} record files into {args.out} (kept {kept} already there)")
    result, steps = run_ablation(
        args.table,
        base,
        args.dataset,
        args.data,
        args.out,
        pano=args.pano,
        bev=args.bev,
        objects=args.objects,
        shards=args.shards,
        depth_shards=args.depth_shards,
        det_shards=args.det_shards,
        det_base=det_base,
        seeds=args.seeds,
        det_seeds=args.det_seeds,
        jobs=args.jobs,
        executor=args.executor,
        only=tuple(args.rows),
        seeds_for=parse_seeds_for(args.seeds_for, "row"),
        pre_base=pre_base,
        pre_seeds=args.pretrain_seeds,
        bev_stores=parse_bev_stores(args.bev_store),
        split=args.split,
        instructions=args.instructions,
        budget=args.budget,
        dry_run=args.dry_run,
        adopt=args.adopt,
        progress=args.progress,
    )
    if args.dry_run:
        return 0
    paths = write_table(result, args.out)
    if args.export:
        copied = export_records(result, paths, args.out, args.export)
        print(f"exported the table and {len(copied)} run records to {args.export}")
    det = steps.det
    det_line = (
        f", detector: {det.trained} trainings, {det.evaluated} evaluations, {det.extracted} BEV stores"
        if det is not None
        else ""
    )
    print(
        f"ran: {steps.trained} navigator trainings, {steps.navigated} navigations, {steps.evaluated} evaluations"
        f"{det_line}, {steps.untrained} untrained BEV stores, {steps.pretrained} pretrainings; wrote "
        f"{', '.join(map(str, paths))}"
    )
    return 0
