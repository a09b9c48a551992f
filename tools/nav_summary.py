#!/usr/bin/env python3
"""Rows of navigator tables side by side on every split they were scored on, against the forward baseline, with the
margin of one row over another against the seeds' spread (the headline table).

    tools/nav_summary.py DIR/components.json [GT/components.json=gt-bev] [--rows "full model" "basic agent"] \
        [--forward val_unseen=FWD.json --forward test=FWD_TEST.json] [--pair "full model" "basic agent"] \
        [--ratio sr] [-o summary.md]

Each table is a ``<table>.json`` written by ``bsg ablate``; its test scores are read from ``<table>-test.json``
beside it when the table was scored on test (``bsg ablate ... --split test``). ``PATH=PREFIX`` names its rows
``PREFIX: row``. The forward metrics are ``bsg eval-nav`` outputs of the forward baseline on each split.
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

from bsg.experiments.summary import collect, markdown, read_forward  # noqa: E402
from m3d2.errors import InputError  # noqa: E402
from m3d2.io.atomic import write_text_atomic  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tables", nargs="+", metavar="TABLE.json[=PREFIX]", help="tables written by 'bsg ablate'")
    parser.add_argument("--rows", nargs="+", default=(), metavar="NAME", help="only these rows (default all)")
    parser.add_argument("--forward", action="append", default=[], metavar="SPLIT=METRICS.json",
                        help="the forward baseline's eval-nav metrics on SPLIT (repeat per split)")
    parser.add_argument("--pair", nargs=2, metavar=("A", "B"), help="print A's margin over B against the pooled std")
    parser.add_argument("--ratio", default="sr", help="the metric of the forward ratio and the margin (default sr)")
    parser.add_argument("-o", "--out", type=Path, help="also write the markdown here")
    args = parser.parse_args()
    try:
        entries, metrics, splits = collect(args.tables, tuple(args.rows))
        if args.ratio not in metrics:
            raise InputError(f"--ratio {args.ratio}: not a metric of the tables (choose from {', '.join(metrics)})")
        text = markdown(entries, metrics, splits, read_forward(args.forward), tuple(args.pair or ()) or None,
                        args.ratio)  # fmt: skip
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(text, end="")
    if args.out:
        write_text_atomic(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
