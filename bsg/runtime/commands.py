"""What the three training commands (``bsg train-det``, ``bsg train-nav``, ``bsg pretrain``) share: the run
arguments (``--config``, ``--out``, ``--resume``, ``--set``, ``--no-progress``) and the end of a run (a one-line
error for a non-finite loss, the learning curve of the main process)."""

from __future__ import annotations

import argparse
import os
import sys
import typing
from pathlib import Path

from bsg.runtime.curve import DET_CURVES, plot_learning_curve
from bsg.runtime.trainer import NonFiniteLoss

RESUME_HELP = (
    "continue the run in --out from last.pt, exactly; --set train.max_minutes=M gives it a longer budget, "
    "--set train.max_steps=N more steps (when optim.min_lr_ratio is 1, a constant rate after warm-up)"
)


def add_run_arguments(parser: argparse.ArgumentParser, shipped: str, example: str) -> None:
    """``--config`` (a YAML file or one of the ``shipped`` names), ``--out``, ``--resume``, ``--set`` (``example``
    in its help) and ``--no-progress``."""
    parser.add_argument("--config", help=f"YAML config, or the name of a shipped one ({shipped})")
    parser.add_argument("--out", required=True, help="run folder (checkpoints, logs, TensorBoard)")
    parser.add_argument("--resume", action="store_true", help=RESUME_HELP)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help=f"override a config field, type-checked (repeatable), e.g. --set {example}",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def finish_training(command: str, out: str | os.PathLike, train: typing.Callable[[], dict], curves=DET_CURVES,
                    after: str = "") -> int:
    """Run ``train()`` (a training run's summary), then on the main process write ``out/learning_curve.png`` of
    ``curves`` and print where it is (and ``after``); a non-finite loss is the one-line ``bsg COMMAND: ...`` and
    exit status 1."""
    try:
        summary = train()
    except NonFiniteLoss as e:
        print(f"bsg {command}: {e}", file=sys.stderr)
        return 1
    if summary["is_main"]:
        png = Path(out) / "learning_curve.png"
        plot_learning_curve(Path(out) / "log.jsonl", png, curves=curves)
        print(f"learning curve: {png}" + (f"\n{after}" if after else ""))
    return 0
