"""``m3d2 stats --tasks WORLD``: every number of a hand-written world checked against a hand computation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from m3d2.cli import main
from m3d2.io.atomic import temporaries
from m3d2.io.connectivity import ConnectivityNode, nav_graph, write_connectivity
from m3d2.io.house import House, HouseLevel, HousePanorama, HouseRegion, write_house
from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import R2RItem, ReverieItem, read_r2r, write_r2r, write_reverie
from m3d2.synth.world import SynthConfig, synth_world
from m3d2.task_stats import (
    REAL_STATS,
    compute_task_stats,
    duplicate_instructions,
    format_tables,
    goal_measures,
    opening_share,
    vocabulary,
    words,
)

LINE, PAIR = "HandScan001", "HandScan002"
# LINE: included a - b - c - d on the x axis at 0, 2, 4, 7 m, f included but isolated, e excluded.
# PAIR: g - h, 1 m apart.
POSITIONS = {LINE: {"a": 0.0, "b": 2.0, "c": 4.0, "d": 7.0, "e": 1.0, "f": 20.0}, PAIR: {"g": 0.0, "h": 1.0}}
EDGES = {LINE: {("a", "b"), ("b", "c"), ("c", "d")}, PAIR: {("g", "h")}}
EXCLUDED = {"e"}


def _nodes(scan: str) -> list[ConnectivityNode]:
    ids = list(POSITIONS[scan])
    nodes = []
    for i in ids:
        pose = np.eye(4)
        pose[0, 3] = POSITIONS[scan][i]
        unobstructed = [(i, j) in EDGES[scan] or (j, i) in EDGES[scan] for j in ids]
        nodes.append(ConnectivityNode(i, pose, i not in EXCLUDED, [True] * len(ids), unobstructed, 1.5))
    return nodes


def _house(scan: str) -> House:
    """Two levels: a, b on level 0; c, d on level 1; f in no region."""
    regions = [HouseRegion(0, 0, "k", (0, 0, 0), (-1, -1, 0), (3, 1, 2), 2.0),
               HouseRegion(1, 1, "b", (5, 0, 3), (3, -1, 3), (8, 1, 5), 2.0)]
    region_of = {"a": 0, "b": 0, "c": 1, "d": 1, "e": 0, "f": -1}
    panoramas = [HousePanorama(name, k, region_of[name], (x, 0, 1.5)) for k, (name, x) in
                 enumerate(POSITIONS[scan].items())]
    levels = [HouseLevel(0, 1, None, (0, 0, 0), (-1, -1, 0), (3, 1, 2)), HouseLevel(1, 1, None, (5, 0, 3),
                                                                                    (3, -1, 3), (8, 1, 5))]
    return House(scan, None, (-1, -1, 0), (8, 1, 5), levels, regions, [], [], [], panoramas, [], [], [], [])


TRAIN = [
    R2RItem(1, LINE, ["a", "b", "c"], 0.0, ["Walk past the table and stop.", "walk past the table, and STOP"], 4.0),
    R2RItem(2, LINE, ["a", "b"], 0.0, ["Go to the kitchen's door.", "Don't stop."], 2.0),
]
VAL_SEEN = [R2RItem(3, LINE, ["d", "c"], 0.0, ["Turn around"], 3.0)]
VAL_UNSEEN = [R2RItem(4, PAIR, ["g", "h"], 0.0, ["Step forward one metre now"], 1.0)]
TEST = [R2RItem(5, PAIR, ["h"], 0.0, ["Go"])]  # the official test shape: the start only


def _world(root, reverie: bool = False, test: bool = True):
    paths = WorldPaths(root)
    for scan in POSITIONS:
        write_connectivity(paths.connectivity(scan), _nodes(scan))
    for split, items in (("train", TRAIN), ("val_seen", VAL_SEEN), ("val_unseen", VAL_UNSEEN), ("test", TEST)):
        if split != "test" or test:
            write_r2r(paths.task("R2R", split), items)
        if reverie:
            write_reverie(paths.task("REVERIE", split), [
                ReverieItem(it.path_id, it.scan, it.path, it.heading, it.instructions, it.distance, obj_id=7,
                            id=f"{it.path_id}_7") for it in items])
    return root


@pytest.fixture
def world(tmp_path):
    return _world(tmp_path / "world")


def test_words_vocabulary_openings_duplicates():
    assert words("Don't walk -- past the 'table', 2nd door.") == ["don't", "walk", "past", "the", "table", "nd",
                                                                 "door"]
    assert vocabulary(["Go left.", "go LEFT, then right"]) == 4
    # 3 times one opening, 11 other openings once, 1 instruction of 3 words: the top 10 hold 3 + 9 of 15
    texts = ["a b c d e"] * 3 + [f"w{chr(97 + k)} b c d" for k in range(11)] + ["a b c"]
    assert opening_share(texts) == pytest.approx(12 / 15)
    assert opening_share(texts, top=1) == pytest.approx(3 / 15)
    assert opening_share([]) is None
    assert duplicate_instructions(TRAIN) == 1  # "walk past ..." twice in path 1 (case and commas aside)
    assert duplicate_instructions([R2RItem(9, LINE, ["a"], 0.0, ["x", "x", "X."])]) == 2


def test_goal_measures_by_hand():
    graph = nav_graph(_nodes(LINE))
    assert sorted(graph) == ["a", "b", "c", "d", "f"]  # e is excluded
    g = goal_measures(graph, ["a", "b", "c"])
    # distances to c: c 0, b 2, a 4, d 3 (not below the 3 m margin: strict, as the evaluator), f unreachable
    assert (g.distance_m, g.edges, g.within_margin) == (pytest.approx(4.0), 2, pytest.approx(2 / 5))
    g = goal_measures(graph, ["a", "b"])  # to b: b 0, a 2, c 2, d 5
    assert (g.distance_m, g.edges, g.within_margin) == (pytest.approx(2.0), 1, pytest.approx(3 / 5))


def test_every_number_of_the_hand_world(world):
    stats = compute_task_stats(world)
    assert list(stats["datasets"]) == ["R2R"]  # no REVERIE files: no REVERIE table
    r2r = stats["datasets"]["R2R"]
    assert list(r2r) == ["train", "val_seen", "val_unseen", "test"]
    train = r2r["train"]
    assert {k: train[k] for k in ("scans", "paths", "instructions", "paths_with_goal", "vocabulary",
                                  "duplicate_instructions")} == {
        "scans": 1, "paths": 2, "instructions": 4, "paths_with_goal": 2, "vocabulary": 11,
        "duplicate_instructions": 1}
    assert train["viewpoints_per_scan"] == {"mean": 5.0, "min": 5, "max": 5}
    assert train["distance_m"] == pytest.approx((4 + 2) / 2)
    assert train["path_edges"] == pytest.approx(1.5)
    assert train["within_margin"] == pytest.approx((2 / 5 + 3 / 5) / 2)
    # openings: (walk past the table) twice, (go to the kitchen's) once; "don't stop" has none
    assert train["opening_share"] == pytest.approx(3 / 4)
    assert train["levels_per_scan"] is None

    seen = r2r["val_seen"]  # d -> c: 3 m; within 3 m of c: b, c
    assert (seen["distance_m"], seen["path_edges"], seen["within_margin"]) == (
        pytest.approx(3.0), 1.0, pytest.approx(2 / 5))
    assert seen["opening_share"] == 0.0  # "turn around": fewer than 4 words
    unseen = r2r["val_unseen"]  # g -> h: 1 m, both within
    assert unseen["viewpoints_per_scan"] == {"mean": 2.0, "min": 2, "max": 2}
    assert (unseen["distance_m"], unseen["within_margin"], unseen["opening_share"]) == (
        pytest.approx(1.0), 1.0, 1.0)
    test = r2r["test"]
    assert (test["paths"], test["paths_with_goal"], test["vocabulary"]) == (1, 0, 1)
    assert test["distance_m"] is test["path_edges"] is test["within_margin"] is None


def test_graph_distance_is_the_file_distance_on_a_synth_world(tmp_path):
    """Synth paths are shortest paths: the graph distance equals each file's ``distance``; one level per house."""
    root = tmp_path / "synth"
    synth_world(root, SynthConfig(houses=3, seed=0, width=32, height=24, r2r_paths_per_house=6,
                                  reverie_paths_per_house=3), workers=1, progress=False)
    from m3d2.task_stats import measure_paths, read_world_tasks

    files = read_world_tasks(root)
    assert {(f.dataset, f.split) for f in files} == {(d, s) for d in ("R2R", "REVERIE")
                                                     for s in ("train", "val_seen", "val_unseen", "test")}
    scans, goals = measure_paths(root, files, levels=True)
    assert {s.levels for s in scans.values()} == {1}
    checked = 0
    for f in files:
        for item, goal in zip(f.items, goals[(f.dataset, f.split)]):
            assert (goal is None) == (f.split == "test")
            if goal is not None:
                assert goal.distance_m == pytest.approx(item.distance)
                assert goal.edges == len(item.path) - 1 and 0 < goal.within_margin <= 1
                checked += 1
    assert checked > 0


def test_levels_from_the_house(world):
    write_house(WorldPaths(world).scan(LINE).house, _house(LINE))
    assert main(["stats", "--tasks", str(world), "--levels"]) == 2  # the PAIR scan has no .house
    house = _house(LINE)
    house.name, house.panoramas = PAIR, [HousePanorama("g", 0, 0, (0, 0, 1.5)), HousePanorama("h", 1, 0, (1, 0, 1.5))]
    write_house(WorldPaths(world).scan(PAIR).house, house)
    r2r = compute_task_stats(world, levels=True)["datasets"]["R2R"]
    assert r2r["train"]["levels_per_scan"] == {"mean": 2.0, "min": 2, "max": 2}  # a, b on level 0; c, d on 1
    assert r2r["val_unseen"]["levels_per_scan"] == {"mean": 1.0, "min": 1, "max": 1}


def test_cli_prints_the_tables_and_writes_the_json(world, capsys):
    _world(world, reverie=True)
    out_json = world / "out" / "task_stats.json"
    assert main(["stats", "--tasks", str(world), "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    for head in ("## R2R train", "## R2R val_seen", "## R2R val_unseen", "## R2R test", "## REVERIE train"):
        assert head in text
    assert "| statistic | this world | real R2R / Matterport3D |" in text
    assert "| start-goal shortest distance, m (mean) | 3.0 | 9.5 |" in text
    assert "| viewpoints within 3 m of the goal (random-stop success) | 50.0 % | 7 % |" in text
    assert "| included viewpoints per scan, mean (min-max) | 5.0 (5-5) | 117.4 (10,567 over 90 scans) |" in text
    assert "| vocabulary (distinct lower-cased words) | 11 | 2,540 |" in text
    assert "| instructions opening with a top-10 4-word opening | 75.0 % | 17 % |" in text
    assert "| instructions | 4 | 14,025 |" in text
    assert "R2R_test.json gives only start viewpoints" in text
    data = json.loads(out_json.read_text())
    assert data["datasets"]["R2R"]["train"]["distance_m"] == pytest.approx(3.0)
    assert data["datasets"]["REVERIE"]["val_unseen"]["within_margin"] == 1.0
    assert data["reference"] == json.loads(json.dumps(REAL_STATS)) and data["margin_m"] == 3.0
    assert temporaries(out_json.parent) == []

    assert main(["stats", "--tasks", str(world), "--json"]) == 0  # no OUT: the JSON on stdout
    assert json.loads(capsys.readouterr().out)["datasets"] == data["datasets"]
    assert main(["stats", "--tasks", str(world), "--no-paper"]) == 0
    text = capsys.readouterr().out
    assert "| statistic | this world |\n" in text and "real R2R" not in text


def test_format_tables_without_test_split(tmp_path):
    text = format_tables(compute_task_stats(_world(tmp_path / "w", test=False)))
    assert "## R2R val_unseen" in text and "## R2R test" not in text


@pytest.mark.parametrize("args, message", [
    ([], "give exactly one of DIR"),
    (["somewhere", "--tasks", "elsewhere"], "give exactly one of DIR"),
])
def test_dir_or_tasks(args, message, capsys):
    assert main(["stats", *args]) == 2
    assert message in capsys.readouterr().err


def test_json_before_dir_still_means_a_build(tmp_path, capsys):
    """'m3d2 stats --json DIR' (the flag before the folder) still reads DIR as a build."""
    assert main(["stats", "--json", str(tmp_path / "nobuild")]) == 2
    err = capsys.readouterr().err
    assert "nobuild" in err and "viewpoints" in err and "give exactly one" not in err


def _error(world, capsys) -> str:
    assert main(["stats", "--tasks", str(world)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    return err


def test_missing_task_file(world, capsys):
    WorldPaths(world).task("R2R", "val_seen").unlink()
    err = _error(world, capsys)
    assert "R2R_val_seen.json: missing task file" in err


def test_reverie_needs_its_three_splits(world, capsys):
    _world(world, reverie=True)
    WorldPaths(world).task("REVERIE", "val_unseen").unlink()
    assert "REVERIE_val_unseen.json: missing task file" in _error(world, capsys)


def test_missing_world(tmp_path, capsys):
    assert "no such world folder" in _error(tmp_path / "none", capsys)


def test_scan_without_connectivity(world, capsys):
    WorldPaths(world).connectivity(PAIR).unlink()
    err = _error(world, capsys)
    assert f"{PAIR}_connectivity.json: missing connectivity file" in err and "R2R_val_unseen.json" in err


def test_path_through_an_excluded_viewpoint(world, capsys):
    path = WorldPaths(world).task("R2R", "train")
    items = read_r2r(path)
    items[1].path = ["a", "e"]
    write_r2r(path, items)
    err = _error(world, capsys)
    assert "R2R_train.json: path_id 2: viewpoint e is not an included viewpoint" in err


def test_unreachable_goal(world, capsys):
    path = WorldPaths(world).task("R2R", "train")
    items = read_r2r(path)
    items[1].path = ["a", "f"]
    write_r2r(path, items)
    assert "goal f cannot be reached from the start a" in _error(world, capsys)
