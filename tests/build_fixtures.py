"""Helpers of the build / shards tests (the shared world and build fixtures live in conftest.py).

It holds no asserts, so it is not assertion-rewritten (PYTEST_DONT_REWRITE): helpers may be imported first.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from m3d2.builder.config import BuildConfig, RunOptions
from m3d2.builder.runner import run_build
from m3d2.builder.scan import run_scan
from m3d2.io.atomic import atomic_write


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


def run_scan_and_hang(task):
    """A worker to kill: writes its pid to ``<out>/../pids/<scan>``, then hangs inside an atomic write of the
    scan's MCAP (so a kill leaves that write's temporary file, as a real kill during the MCAP write does)."""
    pids = Path(task.out).parent / "pids"
    pids.mkdir(exist_ok=True)
    with atomic_write(Path(task.out) / "mcap" / f"{task.scan}.mcap", "wb") as f:
        f.write(b"partial")
        f.flush()
        (pids / task.scan).write_text(str(os.getpid()))
        time.sleep(120)
    return run_scan(task)
