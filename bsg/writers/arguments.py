"""The arguments every store writer that runs a network takes (``extract-bev``, ``extract-pano``,
``extract-objects``)."""

from __future__ import annotations

import argparse

from bsg.runtime.distributed import add_device_argument
from m3d2.annotations import SPLITS


def add_writer_arguments(parser: argparse.ArgumentParser, batch_help: str, workers_help: str) -> None:
    """``-o/--out``, ``--split``, ``--float16``, ``--batch-size`` (default 4), ``--workers`` (default 2),
    ``--device`` and ``--no-progress``."""
    parser.add_argument("-o", "--out", required=True, help="output store folder")
    parser.add_argument("--split", choices=SPLITS, default=None, help="only this split (default: every viewpoint)")
    parser.add_argument("--float16", action="store_true", help="store float16 (half the size)")
    parser.add_argument("--batch-size", type=int, default=4, help=batch_help)
    parser.add_argument("--workers", type=int, default=2, help=workers_help)
    add_device_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
