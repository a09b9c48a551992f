"""The batched nav env: candidates and headings, edge and global moves, budgets, teacher, feature stores."""

import math

import networkx as nx
import numpy as np
import pytest

from bsg.features import FeatureStore, InMemoryFeatureStore, gather, gather_padded
from bsg.nav.data import Episode, load_episodes
from bsg.nav.env import NavEnv
from bsg.nav.graph import ScanGraph, heading_elevation, wrap_angle
from bsg.nav.toy import LINE_SCAN, write_line_world, write_toy_world
from bsg.nav.world import NavWorld
from m3d2.errors import InputError
from m3d2.io.connectivity import ConnectivityNode, write_connectivity
from m3d2.io.layout import WorldPaths

PLUS = "plus0000000"
# c at the origin; n, e, s, w one metre away; u one metre north of n and one up
POS = {"c": (0, 0, 1.5), "n": (0, 1, 1.5), "e": (1, 0, 1.5), "s": (0, -1, 1.5), "w": (-1, 0, 1.5), "u": (0, 2, 2.5)}
EDGES = {("c", "n"), ("c", "e"), ("c", "s"), ("c", "w"), ("n", "u")}


def _plus_world(root):
    ids = list(POS)
    nodes = []
    for a in ids:
        pose = np.eye(4)
        pose[:3, 3] = POS[a]
        links = [(a, b) in EDGES or (b, a) in EDGES for b in ids]
        nodes.append(ConnectivityNode(a, pose, True, links, links, 1.5))
    write_connectivity(WorldPaths(root).connectivity(PLUS), nodes)
    return NavWorld(root)


def _episode(start, heading=math.pi / 2, path=None, scan=PLUS, instr_id="9_0"):
    return Episode(instr_id=instr_id, scan=scan, path=tuple(path or [start]), heading=heading, instruction="x",
                   path_id=9, has_goal=path is not None)


def test_heading_convention():
    heading, elevation = heading_elevation(np.array([[0, 1, 0], [1, 0, 0], [0, -1, 0], [-1, 0, 0], [0, 1, 1.0]]))
    assert np.allclose(heading, [0, math.pi / 2, math.pi, -math.pi / 2, 0])  # 0 = +y, clockwise to +x
    assert np.allclose(elevation, [0, 0, 0, 0, math.pi / 4])  # positive up
    assert np.allclose(wrap_angle([math.pi, -math.pi, 3 * math.pi / 2]), [-math.pi, -math.pi, -math.pi / 2])


def test_scan_graph_matches_networkx(tmp_path):
    write_toy_world(tmp_path, n_scans=1, rows=4, cols=4, paths_per_split=1, splits=("train",))
    world = NavWorld(tmp_path)
    graph = world.graph(world.scans()[0])
    assert len(graph) == 16  # the excluded 17th panorama is not a node
    g = nx.Graph()
    for i in range(len(graph)):
        for j in graph.neighbours(i).tolist():
            g.add_edge(i, j, weight=float(np.linalg.norm(graph.positions[i] - graph.positions[j])))
    ref = dict(nx.all_pairs_dijkstra_path_length(g))
    for a in range(len(graph)):
        for b in range(len(graph)):
            assert graph.dist[a, b] == pytest.approx(ref[a][b], rel=1e-12)
            path = graph.shortest_path(a, b)
            assert path[0] == a and path[-1] == b
            assert all(graph.has_edge(x, y) for x, y in zip(path[:-1], path[1:]))
            assert graph.path_length(path) == graph.dist[a, b]  # left-to-right sums are Dijkstra's, exactly
    assert world.graph(graph.scan) is graph  # computed once, cached


def test_candidates_relative_geometry(tmp_path):
    env = NavEnv(_plus_world(tmp_path))
    obs = env.reset([_episode("c", heading=math.pi / 2)])  # facing +x (east)
    assert obs.viewpoints == ("c",) and obs.position.tolist() == [[0, 0, 1.5]]
    assert obs.cand_viewpoints == (("n", "e", "s", "w"),)  # graph (file) order
    assert np.allclose(obs.cand_heading[0], [-math.pi / 2, 0, math.pi / 2, -math.pi])  # left, ahead, right, behind
    assert np.allclose(obs.cand_elevation[0], 0) and np.allclose(obs.cand_distance[0], 1)
    assert np.allclose(obs.cand_position[0], [POS[v] for v in "nesw"])
    assert obs.keys == [(PLUS, "c")] and obs.cand_keys[0][1] == (PLUS, "e")
    obs = env.step(["n"])
    assert obs.heading[0] == 0.0  # faces the direction of the edge it walked
    up = obs.cand_viewpoints[0].index("u")
    assert obs.cand_elevation[0, up] == pytest.approx(math.pi / 4) and obs.cand_distance[0, up] == math.sqrt(2)


def test_global_move_expands_edge_by_edge(tmp_path):
    env = NavEnv(_plus_world(tmp_path))
    env.reset([_episode("c")])
    env.step(["e"])
    assert env.known_viewpoints(0) == (["c", "e"], ["n", "s", "w"])
    obs = env.step(["w"])  # not adjacent to e, but seen from c: walk e -> c -> w
    traj = env.trajectories()[0]
    assert [vp for vp, _, _ in traj] == ["c", "e", "c", "w"]
    assert [h for _, h, _ in traj][1:] == pytest.approx([math.pi / 2, -math.pi / 2, -math.pi / 2])
    assert obs.steps[0] == 2 and obs.viewpoints[0] == "w"
    with pytest.raises(InputError, match=r"instruction 9_0: 'u' is not a neighbour or a known viewpoint of 'w'"):
        env.step(["u"])  # u has never been seen


def test_local_only_and_bad_targets(tmp_path):
    env = NavEnv(_plus_world(tmp_path), global_moves=False)
    env.reset([_episode("c")])
    env.step(["e"])
    with pytest.raises(InputError, match="not a navigable neighbour of 'e'"):
        env.step(["w"])
    with pytest.raises(InputError, match="is not a viewpoint of scan"):
        env.step(["nowhere"])
    with pytest.raises(InputError, match="to itself"):
        env.step(["e"])
    with pytest.raises(InputError, match="2 actions for 1 episodes"):
        env.step([None, None])


def test_stop_budget_and_batch_padding(tmp_path):
    world = _plus_world(tmp_path)
    write_line_world(tmp_path)
    env = NavEnv(world, max_actions=2)
    eps = [_episode("c"), _episode("v0", scan=LINE_SCAN, instr_id="1_0"), _episode("u", instr_id="2_0")]
    obs = env.reset(eps)
    assert obs.cand_mask.tolist() == [[True] * 4, [True, False, False, False], [True, False, False, False]]
    assert obs.cand_position[1, 1:].tolist() == [[0, 0, 0]] * 3  # padding is zero
    obs = env.step(["e", "v1", None])
    assert obs.done.tolist() == [False, False, True] and obs.steps.tolist() == [1, 1, 0]
    assert not obs.cand_mask[2].any()  # a stopped episode offers nothing
    obs = env.step(["c", "v2", "n"])  # the stopped episode's action is ignored
    assert obs.done.all() and obs.steps.tolist() == [2, 2, 0]  # the budget of 2 actions is spent
    assert [len(t) for t in env.trajectories()] == [3, 3, 1]
    sub = env.submission([5, None, 3])
    assert sub[1] == {"instr_id": "1_0", "predObjId": -1,
                      "trajectory": [["v0", math.pi / 2, 0.0], ["v1", math.pi / 2, 0.0], ["v2", math.pi / 2, 0.0]]}


def test_teacher_follows_shortest_path(tmp_path):
    write_line_world(tmp_path)
    world = NavWorld(tmp_path)
    env = NavEnv(world)
    (ep, _) = load_episodes(world, "r2r", "val_seen")
    env.reset([ep])
    walked = []
    while not env.done.all():
        target = env.teacher_targets()[0]
        walked.append(target)
        env.step([target])
    assert walked == ["v1", "v2", "v3", None]
    assert env.trajectories()[0][-1][0] == "v3"


def test_feature_store(tmp_path):
    store = InMemoryFeatureStore({(PLUS, v): np.full(3, i, dtype=np.float32) for i, v in enumerate(POS)})
    assert isinstance(store, FeatureStore) and len(store) == 6
    env = NavEnv(_plus_world(tmp_path))
    obs = env.reset([_episode("c"), _episode("u", instr_id="2_0")])
    assert gather(store, obs.keys).tolist() == [[0] * 3, [5] * 3]
    cands = gather_padded(store, obs.cand_keys, obs.cand_mask.shape[1])  # (B, K, 3)
    assert cands.shape == (2, 4, 3) and cands[0, :, 0].tolist() == [1, 2, 3, 4]
    assert cands[1, :, 0].tolist() == [1, 0, 0, 0]  # u sees n only; the rest is padding
    with pytest.raises(InputError, match="no features for scan 'plus0000000' viewpoint 'zz'"):
        store.get(PLUS, "zz")
    with pytest.raises(InputError, match="differ in shape"):
        InMemoryFeatureStore({("a", "b"): np.zeros(2), ("a", "c"): np.zeros(3)})


def test_graph_from_nodes_ignores_direction_of_unobstructed():
    a = ConnectivityNode("a", np.eye(4), True, [False, True], [False, True], 1.5)
    pose = np.eye(4)
    pose[:3, 3] = (0, 2, 0)
    b = ConnectivityNode("b", pose, True, [False, False], [False, False], 1.5)
    graph = ScanGraph.from_nodes("s", [a, b])
    assert graph.has_edge(0, 1) and graph.has_edge(1, 0) and graph.dist[1, 0] == 2.0
    assert graph.nbr_heading.tolist() == [0.0, math.pi]  # a -> b faces +y, b -> a faces -y


def test_a_bad_action_leaves_the_batch_unchanged(tmp_path):
    env = NavEnv(_plus_world(tmp_path))
    env.reset([_episode("c"), _episode("c", instr_id="2_0")])
    with pytest.raises(InputError, match="instruction 2_0"):
        env.step(["e", "u"])
    assert env.observe().viewpoints == ("c", "c") and env.observe().steps.tolist() == [0, 0]
