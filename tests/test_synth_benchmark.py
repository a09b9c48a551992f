"""The benchmark preset (``m3d2 synth --preset benchmark``): large houses, two storeys joined by stairs, R2R's path
rule. The contracts every world holds (formats, conventions, consistency) run on it in test_synth.py."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

from m3d2.io.connectivity import nav_graph, read_connectivity, read_scans_txt
from m3d2.io.house import read_house
from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import read_r2r, read_reverie
from m3d2.synth.navgraph import prune_shortcuts
from m3d2.synth.world import PRESETS, preset_config, synth_world


def _scans(root):
    return read_scans_txt(WorldPaths(root).connectivity_dir / "scans.txt")


def _summary(root):
    return json.loads((root / "synth.json").read_text())


def test_houses_have_real_scan_sizes(bench_world):
    w = WorldPaths(bench_world)
    for scan in _scans(bench_world):
        included = [n for n in read_connectivity(w.connectivity(scan)) if n.included]
        assert 60 <= len(included) <= 150, (scan, len(included))
        house = read_house(w.scan(scan).house)
        kinds = [r.label for r in house.regions]
        assert kinds.count("b") >= 2 and kinds.count("h") >= 3, "several rooms of one kind, corridors"
        assert len(house.objects) > 250


def test_two_storeys_are_joined_by_the_stairs(bench_world):
    """A two-storey house (seed 0 has one among its 3): two L lines, regions on level 1, a staircase and its
    railing, and one navigation graph whose included viewpoints stand on both floors (so paths can climb)."""
    w = WorldPaths(bench_world)
    two = [h["scan"] for h in _summary(bench_world)["houses"] if h["levels"] == 2]
    assert two, "the preset draws two storeys for 60 % of the houses"
    scan = two[0]
    house = read_house(w.scan(scan).house)
    assert [lv.index for lv in house.levels] == [0, 1]
    assert {r.level for r in house.regions} == {0, 1}
    names = {house.categories[o.category].mapping_name for o in house.objects}
    assert {"stairs", "railing"} <= names
    nodes = read_connectivity(w.connectivity(scan))
    g = nav_graph(nodes)
    assert nx.is_connected(g)
    floors = np.array([n.position[2] - n.height for n in nodes if n.included])
    low, high = floors.min(), floors.max()
    assert high - low > 2.4, "viewpoints on both storeys"
    on_stairs = (floors > low + 0.3) & (floors < high - 0.3)
    assert 1 <= on_stairs.sum() <= 4, "the tread viewpoints of the one staircase"
    # A shortest path from the lowest to the highest floor exists and climbs through the tread viewpoints.
    by_floor = {n.image_id: n.position[2] - n.height for n in nodes if n.included}
    a = min(by_floor, key=by_floor.get)
    b = max(by_floor, key=by_floor.get)
    climb = [by_floor[v] for v in nx.shortest_path(g, a, b)]
    assert np.abs(np.diff(climb)).max() < 0.6 * (high - low), "the climb goes tread by tread, no edge jumps a storey"


def test_prune_shortcuts_drops_edges_past_a_joined_viewpoint():
    # a (0, 0) - b (2, 0) with c (1, 0.5) joined to both: |ac| = |cb| = 1.118; 1.118 * 1.1 < 2 drops a-b,
    # 1.118 * 2 > 2 keeps it; d far off shares no edge and changes nothing.
    pos = np.array([[0.0, 0.0, 1.5], [2.0, 0.0, 1.5], [1.0, 0.5, 1.5], [5.0, 5.0, 1.5]])
    edges = np.zeros((4, 4), bool)
    for i, j in [(0, 1), (0, 2), (1, 2), (2, 3)]:
        edges[i, j] = edges[j, i] = True
    kept = prune_shortcuts(edges, pos, 1.1)
    expected = edges.copy()
    expected[0, 1] = expected[1, 0] = False
    np.testing.assert_array_equal(kept, expected)
    np.testing.assert_array_equal(prune_shortcuts(edges, pos, 2.0), edges)
    # An equilateral triangle has no shortcut (at a ratio above 1: its sides are equal up to rounding).
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, np.sqrt(3) / 2, 0.0]])
    full = ~np.eye(3, dtype=bool)
    np.testing.assert_array_equal(prune_shortcuts(full, tri, 1.01), full)


def test_prune_shortcuts_keeps_components():
    rng = np.random.default_rng(3)
    pos = np.c_[rng.uniform(0, 12, (80, 2)), np.zeros(80)]
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    edges = (dist < 2.6) & (rng.random((80, 80)) < 0.8)
    edges = np.triu(edges, 1)
    edges = edges | edges.T
    kept = prune_shortcuts(edges, pos, 1.0)
    assert kept.sum() < edges.sum() and not (kept & ~edges).any()
    np.testing.assert_array_equal(kept, kept.T)

    def components(mask):
        return sorted(sorted(c) for c in nx.connected_components(nx.from_numpy_array(mask.astype(int))))

    assert components(kept) == components(edges)


def test_benchmark_edges_join_neighbours(bench_world):
    """The preset prunes shortcuts: no edge a-b has a viewpoint joined to both that is nearer to each by 1.1x."""
    w = WorldPaths(bench_world)
    for scan in _scans(bench_world):
        nodes = [n for n in read_connectivity(w.connectivity(scan)) if n.included]
        pos = np.array([n.position for n in nodes])
        g = nav_graph(read_connectivity(w.connectivity(scan)))
        index = {n.image_id: k for k, n in enumerate(nodes)}
        edges = np.zeros((len(nodes), len(nodes)), bool)
        for a, b in g.edges:
            edges[index[a], index[b]] = edges[index[b], index[a]] = True
        np.testing.assert_array_equal(prune_shortcuts(edges, pos, 1.1), edges)


def test_default_world_has_no_benchmark_categories(tiny_world):
    """The default world's .house files are as before the preset existed: no stairs, railing or extra kinds."""
    for scan in _scans(tiny_world):
        house = read_house(WorldPaths(tiny_world).scan(scan).house)
        names = {c.mapping_name for c in house.categories}
        assert not names & {"stairs", "railing", "washing machine"}
        assert {r.level for r in house.regions} == {0} and len(house.levels) == 1


def test_r2r_path_rule(bench_world):
    """R2R: shortest paths of 4-6 edges (5-7 viewpoints), at least 5 m."""
    w = WorldPaths(bench_world)
    graphs = {s: nav_graph(read_connectivity(w.connectivity(s))) for s in _scans(bench_world)}
    items = [it for split in ("train", "val_seen", "val_unseen") for it in read_r2r(w.task("R2R", split))]
    assert len(items) >= 10
    for it in items:
        assert 5 <= len(it.path) <= 7 and it.distance >= 5.0
        d = nx.dijkstra_path_length(graphs[it.scan], it.path[0], it.path[-1])
        assert it.distance == pytest.approx(d)
    rev = [it for split in ("train", "val_unseen") for it in read_reverie(w.task("REVERIE", split))]
    assert rev and all(5 <= len(it.path) <= 7 for it in rev)


def test_preset_is_deterministic_and_overridable(tmp_path):
    cfg = preset_config(
        "benchmark", houses=1, seed=3, width=24, height=16, r2r_paths_per_house=2, reverie_paths_per_house=1
    )
    assert cfg.plan == "large" and cfg.houses == 1 and PRESETS["benchmark"]["houses"] == 60
    a, b = tmp_path / "a", tmp_path / "b"
    synth_world(a, cfg, workers=1, progress=False)
    synth_world(b, cfg, workers=1, progress=False)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    with pytest.raises(ValueError, match="preset"):
        preset_config("huge")
    with pytest.raises(ValueError, match="plan"):
        synth_world(tmp_path / "c", preset_config("benchmark", plan="castle"), progress=False)


def test_cli_preset(tmp_path, capsys):
    from m3d2.cli import main

    out = tmp_path / "w"
    args = ["synth", "--preset", "benchmark", "--houses", "1", "--image-size", "24x16", "--r2r-paths", "2"]
    assert main([*args, "--reverie-paths", "1", "--workers", "1", "--quiet", "--out", str(out)]) == 0
    cfg = _summary(out)["config"]
    assert cfg["plan"] == "large" and cfg["language"] == "grammar" and cfg["width"] == 24
    assert "wrote 1 houses" in capsys.readouterr().out
