"""Shared fixtures: a tiny procedural world and its Matterport3D^2 build, made once per test session."""

from __future__ import annotations

import pytest

from m3d2.synth.world import SynthConfig, preset_config, synth_world

TINY = SynthConfig(houses=3, seed=0, width=64, height=48, r2r_paths_per_house=6, reverie_paths_per_house=3)
# The benchmark preset at test size: 3 large houses (seed 1: two of them have two storeys), tiny images.
BENCH = preset_config(
    "benchmark", houses=3, seed=1, width=32, height=24, r2r_paths_per_house=6, reverie_paths_per_house=3
)


def pytest_collection_modifyitems(items):
    """The slow end-to-end runs have no per-test timeout (pyproject's ``timeout`` guards the default suite)."""
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(0))


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory):
    """Path of a 3-house world at 64x48 (train / val_unseen / test: one house each)."""
    root = tmp_path_factory.mktemp("tiny_world")
    synth_world(root, TINY, workers=1, progress=False)
    return root


@pytest.fixture(scope="session")
def bench_world(tmp_path_factory):
    """Path of a 3-house world of the benchmark preset at 32x24 (large houses, grammar instructions)."""
    root = tmp_path_factory.mktemp("bench_world")
    synth_world(root, BENCH, workers=2, progress=False)
    return root


@pytest.fixture(params=["tiny_world", "bench_world"])
def any_world(request):
    """Each world the synth contracts must hold for: the default (tiny) one and the benchmark preset."""
    return request.getfixturevalue(request.param)


@pytest.fixture(scope="session")
def build_world(tiny_world):
    """The world the build / shards tests use (the tiny world). Do not modify it."""
    return tiny_world


@pytest.fixture(scope="session")
def built(tiny_world, tmp_path_factory):
    """The build folder of the tiny world (default build config). Do not modify it."""
    from build_fixtures import build

    out = tmp_path_factory.mktemp("built") / "out"
    build(tiny_world, out)
    return out
