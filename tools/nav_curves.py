#!/usr/bin/env python3
"""Draw learning curves of navigator tables: validation SR (or SPL) against training episodes, per row the mean over
its seeds with the spread shaded, several tables on the same axes.

    tools/nav_curves.py DIR/components.json [GT/components.json=gt-bev] [--rows "full model" "basic agent"] \
        [--metric sr] -o docs/.../r2r_curves.png

Each table is a ``<table>.json`` written by ``bsg ablate`` (its seeds' curves come from their runs' ``log.jsonl``);
``PATH=PREFIX`` names its rows ``PREFIX: row``, e.g. the same rows trained on the ground-truth BEV store.
"""

from __future__ import annotations

try:
    import bsg  # noqa: F401
except ModuleNotFoundError:  # run from a shell without the venv: re-run with the repository's .venv
    from _venv import rerun_with_repo_venv

    rerun_with_repo_venv("bsg")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from bsg.experiments.plan import CURVE_METRICS  # noqa: E402
from bsg.experiments.report import curve_series, plot_curves  # noqa: E402
from bsg.experiments.summary import load_table  # noqa: E402
from m3d2.errors import InputError  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tables", nargs="+", metavar="TABLE.json[=PREFIX]", help="tables written by 'bsg ablate'")
    parser.add_argument("--rows", nargs="+", default=(), metavar="NAME", help="only these rows (default all)")
    parser.add_argument("--metric", default="sr", choices=CURVE_METRICS, help="validation metric (default sr)")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("-o", "--out", required=True, type=Path, help="output PNG")
    args = parser.parse_args()
    try:
        series = []
        for item in args.tables:
            result, prefix = load_table(item)
            series += curve_series(result, tuple(args.rows), prefix)
        if not series:
            raise InputError(f"--rows {' '.join(args.rows)}: in none of the tables")
        plot_curves(series, args.out, args.metric, args.title)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({len(series)} rows)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
