#!/usr/bin/env python3
"""Draw the learning curve of a detector run (train loss, val mAP / mAR at 0.25 and 0.50) from its log.jsonl.

    tools/det_learning_curve.py RUN [-o RUN/learning_curve.png]

``bsg train-det`` writes RUN/learning_curve.png at the end of a run; this redraws it at any time (mid-run too).
"""

from __future__ import annotations

try:
    import bsg  # noqa: F401
except ModuleNotFoundError:  # run from a shell without the venv: re-run with the repository's .venv
    from _venv import rerun_with_repo_venv

    rerun_with_repo_venv("bsg")

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402

from bsg.runtime.curve import plot_learning_curve  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="run folder written by 'bsg train-det' (holds log.jsonl)")
    parser.add_argument("-o", "--out", type=Path, help="output PNG (default RUN/learning_curve.png)")
    args = parser.parse_args()
    log = args.run / "log.jsonl"
    if not log.is_file():
        parser.error(f"{log}: not found (expected a run folder written by 'bsg train-det')")
    out = args.out or args.run / "learning_curve.png"
    plot_learning_curve(log, out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
