"""Helpers of the build / shards tests (the shared world and build fixtures live in conftest.py).

It holds no asserts, so it is not assertion-rewritten (PYTEST_DONT_REWRITE): helpers may be imported first.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from m3d2.build.config import BuildConfig, RunOptions
from m3d2.build.runner import run_build
from m3d2.build.scan import run_scan


def config_for(world: Path, **overrides) -> BuildConfig:
    """The build config of a world folder (its connectivity and splits next to v1/scans)."""
    world = Path(world)
    return BuildConfig(scans=str(world / "v1" / "scans"), connectivity=str(world / "connectivity"),
                       splits=str(world / "splits"), **overrides)


def build(world: Path, out: Path, workers: int = 1, **overrides) -> dict:
    """Build ``world`` into ``out`` without progress bars; returns the manifest (plus ``run``)."""
    return run_build(config_for(world, **overrides), RunOptions(out=str(out), workers=workers, progress=False))


def copy_world(world: Path, dest: Path) -> Path:
    """A private copy of a world folder (tests that corrupt inputs work on one)."""
    shutil.copytree(world, dest)
    return dest


def run_scan_or_die(task):
    """``run_scan``, except that the worker process exits abruptly on the val_unseen scan (a killed worker).
    Importable by reference, so a process pool can run it."""
    if task.split == "val_unseen":
        os._exit(3)
    return run_scan(task)
