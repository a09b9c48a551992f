"""A tiny procedural world and its build, made once per test session and shared by the build / shards tests.

Test modules load it with ``pytest_plugins = ["build_fixtures"]`` (fixtures ``build_world`` and ``built``) and
may import its helpers. Results are cached in this module, so every test module sees the same folders.
It holds no asserts, so it is not assertion-rewritten (PYTEST_DONT_REWRITE): helpers may be imported first.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from m3d2.build.config import BuildConfig, RunOptions
from m3d2.build.runner import run_build
from m3d2.build.scan import run_scan
from m3d2.synth.world import SynthConfig, synth_world

WORLD = SynthConfig(houses=3, seed=0, width=64, height=48, r2r_paths_per_house=4, reverie_paths_per_house=2)
_CACHE: dict[str, Path] = {}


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


@pytest.fixture(scope="session")
def build_world(tmp_path_factory) -> Path:
    """A 3-house world at 64x48 (train / val_unseen / test: one house each). Do not modify it."""
    if "world" not in _CACHE:
        root = tmp_path_factory.mktemp("build_world")
        synth_world(root, WORLD, workers=1, progress=False)
        _CACHE["world"] = root
    return _CACHE["world"]


@pytest.fixture(scope="session")
def built(build_world, tmp_path_factory) -> Path:
    """The build folder of :func:`build_world` (default config). Do not modify it."""
    if "built" not in _CACHE:
        out = tmp_path_factory.mktemp("built") / "out"
        build(build_world, out)
        _CACHE["built"] = out
    return _CACHE["built"]
