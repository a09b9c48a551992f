"""``m3d2 stats DIR``: the paper-style statistics table of a build (viewpoints with boxes, boxes per class).

The table puts each split of the build beside the numbers the paper reports for its real Matterport3D^2
build (supplementary Table "Statistics of Matterport3D^2"), for comparison. ``m3d2 stats --tasks WORLD`` prints
the navigation-benchmark statistics of a world folder instead (:mod:`m3d2.task_stats`).
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.compute as pc
import pyarrow.dataset as ds

from m3d2.annotations import SPLITS, load_classes
from m3d2.errors import FormatError, InputError
from m3d2.shards.manifest import read_manifest
from m3d2.task_stats import compute_task_stats, format_tables, write_stats_json

# Paper: viewpoints with objects, boxes per class in class-id order (chair ... appliances), overall.
PAPER_STATS = {
    "train": (3463, (14665, 18394, 5511, 8493, 3632, 5534, 13918, 1056, 1100, 2215, 1875, 1831, 605, 1745, 8171,
                     2629, 847), 92221),
    "val_unseen": (439, (1634, 2456, 863, 1388, 726, 1491, 1501, 176, 97, 211, 223, 179, 48, 72, 762, 380, 107),
                   12314),
    "test": (829, (2388, 4105, 1009, 2492, 1223, 1411, 2365, 289, 285, 277, 1063, 601, 228, 323, 1469, 547, 357),
             20432),
}
PAPER_SPLIT_NAMES = {"train": "train seen", "val_unseen": "val unseen", "test": "test unseen"}


def _dataset(root: Path, table: str) -> ds.Dataset:
    folder = root / table
    if not folder.is_dir():
        raise FormatError(folder, None, "table", f"a Parquet dataset folder '{table}/' (a build folder)", "missing")
    return ds.dataset(folder, format="parquet", partitioning="hive")


def compute_stats(root: str | Path) -> dict:
    """``{split: {"viewpoints", "viewpoints_with_boxes", "boxes", "per_class": {class name: n}}}`` for the
    splits present in the build (class names in class-id order, zeros included)."""
    root = Path(root)
    names = [c.name for c in load_classes()]
    vps = _dataset(root, "viewpoints").to_table(columns=["split", "num_boxes"])
    boxes = _dataset(root, "boxes").to_table(columns=["split", "class_name"])
    out = {}
    present = set(vps["split"].to_pylist())
    for split in [s for s in SPLITS if s in present] + sorted(present - set(SPLITS)):
        v = vps.filter(pc.equal(vps["split"], split))
        b = boxes.filter(pc.equal(boxes["split"], split))
        counts = dict.fromkeys(names, 0)
        if b.num_rows:
            for row in b.group_by("class_name").aggregate([("class_name", "count")]).to_pylist():
                counts[row["class_name"]] = row["class_name_count"]
        out[split] = {
            "viewpoints": v.num_rows,
            "viewpoints_with_boxes": int(pc.sum(pc.greater(v["num_boxes"], 0)).as_py() or 0),
            "boxes": b.num_rows,
            "per_class": counts,
        }
    return out


def format_table(stats: dict, paper: bool = True) -> str:
    """A fixed-width text table: one row per split of the build (and the paper's row beside it)."""
    classes = load_classes()
    head = ["split", "source", "vps", "vps+box", *[c.paper_name for c in classes], "overall"]
    rows = []
    for split, s in stats.items():
        rows.append([split, "build", str(s["viewpoints"]), str(s["viewpoints_with_boxes"]),
                     *[str(s["per_class"][c.name]) for c in classes], str(s["boxes"])])
        if paper and split in PAPER_STATS:
            n_vp, per_class, total = PAPER_STATS[split]
            rows.append(["", f"paper ({PAPER_SPLIT_NAMES[split]})", "-", str(n_vp), *map(str, per_class), str(total)])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def line(cells):
        return "  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    rule = "-" * len(line(head))
    legend = ("vps = viewpoints, vps+box = viewpoints with at least one box (the paper's 'viewpoints'); "
              "paper = the real Matterport3D^2 build of the paper")
    return "\n".join([line(head), rule, *map(line, rows), rule, legend])


def format_skips(manifest: dict) -> str:
    """Lines summarising failed scans and skipped / non-target objects of a manifest."""
    t = manifest.get("totals", {})
    lines = [f"scans: {t.get('scans_ok', 0)} ok, {t.get('scans_failed', 0)} failed; "
             f"objects boxed: {t.get('objects', 0)}"]
    skipped = t.get("skipped", {})
    lines.append("target objects without a box: " + (", ".join(f"{k} {v}" for k, v in skipped.items()) or "none"))
    non_target = t.get("non_target", {})
    lines.append("objects of other classes (not annotated): " + (", ".join(f"{k} {v}" for k, v in
                                                                            non_target.items()) or "none"))
    for scan, e in manifest.get("scans", {}).items():
        if e.get("status") != "ok":
            lines.append(f"failed scan {scan}: {e.get('reason')}")
    return "\n".join(lines)


def add_arguments(p) -> None:
    p.add_argument("root", metavar="DIR", nargs="?", help="build folder written by 'm3d2 build'")
    p.add_argument("--tasks", metavar="WORLD",
                   help="instead of DIR: the R2R / REVERIE statistics of a world folder ('m3d2 synth --out', or the "
                        "official files arranged alike) beside real R2R")
    p.add_argument("--json", nargs="?", const=True, default=None, metavar="OUT",
                   help="DIR: print the statistics as JSON instead of a table; --tasks: also write them to OUT "
                        "(without OUT: print the JSON instead of the tables)")
    p.add_argument("--levels", action="store_true",
                   help="--tasks: also count the levels per scan (reads every scan's .house file)")
    p.add_argument("--no-paper", action="store_true", help="leave out the paper's (with --tasks: real R2R's) numbers")


def run(args) -> int:
    if args.root is None and args.tasks is None and isinstance(args.json, str):
        args.root, args.json = args.json, True  # 'm3d2 stats --json DIR', as before --json took a value
    if (args.root is None) == (args.tasks is None):
        raise InputError("give exactly one of DIR (a build folder) or --tasks WORLD (a world folder)")
    if args.tasks is not None:
        return _run_tasks(args)
    if isinstance(args.json, str):
        raise InputError(f"--json {args.json}: with DIR, --json takes no file (it prints the JSON); "
                         "--json OUT goes with --tasks")
    if args.levels:
        raise InputError("--levels goes with --tasks WORLD")
    stats = compute_stats(args.root)
    manifest = read_manifest(args.root)
    if args.json:
        print(json.dumps({"splits": stats, "totals": manifest.get("totals", {})}, indent=1, sort_keys=True))
        return 0
    print(format_table(stats, paper=not args.no_paper))
    print(format_skips(manifest))
    return 0


def _run_tasks(args) -> int:
    stats = compute_task_stats(args.tasks, levels=args.levels)
    if args.json is True:
        print(json.dumps(stats, indent=1, sort_keys=True))
        return 0
    if args.json is not None:
        write_stats_json(args.json, stats)
    print(format_tables(stats, reference=not args.no_paper))
    return 0
