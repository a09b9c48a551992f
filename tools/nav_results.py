#!/usr/bin/env python3
"""Tables of the navigator runs of tools/nav_runs.sh beside the baselines of the demo and the paper's numbers.

    tools/nav_results.py [--demo demo]      # prints Markdown; reads DEMO/runs/*/val_unseen_metrics.json
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

try:
    import bsg  # noqa: F401
except ModuleNotFoundError:  # run from a shell without the venv: re-run with the repository's .venv
    from _venv import rerun_with_repo_venv

    rerun_with_repo_venv("bsg")

PAPER_SR = {("r2r", "pano"): 71.52, ("r2r", "bsg"): 65.56, ("r2r", "full"): 73.73,
            ("reverie", "pano"): 46.98, ("reverie", "bsg"): 39.03, ("reverie", "full"): 52.12}  # Table 4, val_unseen
KEYS = {"r2r": ("tl", "ne", "sr", "osr", "spl", "ndtw"), "reverie": ("tl", "ne", "sr", "osr", "spl", "rgs", "rgspl")}
LABEL = {"tl": "TL (m)", "ne": "NE (m)", "sr": "SR", "osr": "OSR", "spl": "SPL", "ndtw": "nDTW", "rgs": "RGS",
         "rgspl": "RGSPL"}


def cell(k: str, v: float) -> str:
    return f"{v:.2f}" if k in ("tl", "ne") else f"{100 * v:.2f}"


def spread(runs: list[dict], key: str, scale: float = 100.0) -> str:
    vals = [scale * m[key] for m in runs]
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{statistics.mean(vals):.2f} +- {sd:.2f} ({', '.join(f'{v:.1f}' for v in vals)})"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demo", default="demo")
    args = p.parse_args()
    demo = Path(args.demo)
    for dataset in ("r2r", "reverie"):
        keys = KEYS[dataset]
        print(f"\n{dataset.upper()} val_unseen\n")
        print("| agent | steps | minutes | " + " | ".join(LABEL[k] for k in keys) + " | paper SR |")
        print("|---|---|---|" + "---|" * (len(keys) + 1))
        for agent in ("stop", "random", "forward"):
            f = demo / "nav" / f"{dataset}_{agent}_metrics.json"
            if f.exists():
                m = json.loads(f.read_text())
                print(f"| {agent} | | | " + " | ".join(cell(k, m[k]) for k in keys) + " | |")
        for run in sorted((demo / "runs").glob(f"{dataset}_*")):
            f = run / "val_unseen_metrics.json"
            if not f.exists():
                continue
            m, info = json.loads(f.read_text()), json.loads((run / "run.json").read_text())
            branch = run.name.split("_")[1]
            paper = PAPER_SR.get((dataset, branch), "")
            print(f"| {run.name} | {info.get('steps')} | {info.get('train_minutes')} | "
                  + " | ".join(cell(k, m[k]) for k in keys) + f" | {paper} |")
    groups: dict[str, list[dict]] = {}
    for run in sorted((demo / "runs").glob("demo_*_s*")):
        f = run / "val_unseen_metrics.json"
        if f.exists():
            groups.setdefault(run.name.rsplit("_s", 1)[0], []).append(json.loads(f.read_text()))
    if groups:
        print("\nR2R val_unseen, nav_demo (100 steps), seeds: mean +- std (each seed)\n")
        print("| runs | n | SR | SPL | TL (m) |")
        print("|---|---|---|---|---|")
        for name, ms in groups.items():
            print(f"| {name} | {len(ms)} | {spread(ms, 'sr')} | {spread(ms, 'spl')} | {spread(ms, 'tl', 1.0)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
