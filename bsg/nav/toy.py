"""Tiny navigation worlds (jittered grid graphs + R2R / REVERIE tasks) for tests, benchmarks and docs.

Not a substitute for ``m3d2 synth`` (no meshes or images): only the files the navigation stack reads, in the
official formats, so the env, the metrics and the commands can be exercised in milliseconds. Scan ids are 11
characters (``toy00000000``), viewpoint ids 32 hex digits like the real ones; each scan has one excluded panorama.
"""

from __future__ import annotations

import hashlib
import os

import networkx as nx
import numpy as np

from bsg.nav.graph import ScanGraph
from m3d2.io.connectivity import ConnectivityNode, write_connectivity, write_scans_txt
from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import BBoxEntry, R2RItem, ReverieItem, hide_goal, write_bboxes, write_r2r, write_reverie

_ROOMS = ("kitchen", "hallway", "bedroom", "bathroom", "living room", "office", "stairs", "dining room")
_THINGS = ("chair", "table", "sofa", "lamp", "plant", "picture", "sink", "cabinet")
_TURNS = ("left", "right", "straight")


def _vp_id(scan: str, key: str) -> str:
    return hashlib.md5(f"{scan}/{key}".encode()).hexdigest()


def grid_connectivity(scan: str, rows: int, cols: int, spacing: float, rng: np.random.Generator,
                      drop: float = 0.25) -> list[ConnectivityNode]:
    """A jittered ``rows x cols`` grid, 4-neighbour edges with about ``drop`` of them removed (staying connected),
    plus one excluded panorama linked to its neighbour (which the nav graph must ignore)."""
    n = rows * cols
    xy = np.stack(np.meshgrid(np.arange(cols), np.arange(rows)), -1).reshape(n, 2) * spacing
    xy = xy + rng.uniform(-0.2, 0.2, size=(n, 2)) * spacing
    z = 1.5 + rng.uniform(-0.05, 0.05, size=n)
    grid = nx.grid_2d_graph(rows, cols)
    edges = sorted(grid.edges)
    for k in rng.permutation(len(edges)).tolist():
        if rng.random() < drop:
            grid.remove_edge(*edges[k])
            if not nx.is_connected(grid):
                grid.add_edge(*edges[k])
    adj = np.zeros((n + 1, n + 1), dtype=bool)
    for (r0, c0), (r1, c1) in grid.edges:
        adj[r0 * cols + c0, r1 * cols + c1] = adj[r1 * cols + c1, r0 * cols + c0] = True
    adj[n, 0] = adj[0, n] = True  # the excluded panorama
    pos = np.concatenate([np.column_stack([xy, z]), [[xy[0, 0] - spacing, xy[0, 1], 1.5]]])
    nodes = []
    for i in range(n + 1):
        pose = np.eye(4)
        pose[:3, 3] = pos[i]
        near = np.linalg.norm(pos[:, :2] - pos[i, :2], axis=1) < 2.5 * spacing
        near[i] = False
        nodes.append(ConnectivityNode(
            image_id=_vp_id(scan, str(i)), pose=pose, included=i < n, visible=(adj[i] | near).tolist(),
            unobstructed=adj[i].tolist(), height=1.5,
        ))
    return nodes


def _instruction(rng: np.random.Generator, words: int) -> str:
    parts = []
    for _ in range(words):
        parts.append(f"walk past the {_ROOMS[rng.integers(len(_ROOMS))]} and turn {_TURNS[rng.integers(3)]}")
    return ", then ".join(parts) + f" . stop next to the {_THINGS[rng.integers(len(_THINGS))]} ."


def _sample_paths(graph: ScanGraph, rng: np.random.Generator, count: int, min_edges: int, max_edges: int):
    hops = np.array([[len(graph.shortest_path(a, b)) - 1 for b in range(len(graph))] for a in range(len(graph))])
    pairs = np.argwhere((hops >= min_edges) & (hops <= max_edges))
    picks = rng.choice(len(pairs), size=count, replace=len(pairs) < count)
    return [graph.shortest_path(int(a), int(b)) for a, b in pairs[picks]]


def write_toy_world(root: str | os.PathLike, n_scans: int = 2, rows: int = 4, cols: int = 5, spacing: float = 2.0,
                    paths_per_split: int = 6, seed: int = 0,
                    splits: tuple[str, ...] = ("train", "val_seen", "val_unseen", "test")) -> list[str]:
    """Write connectivity, ``scans.txt``, ``R2R_<split>.json``, ``REVERIE_<split>.json``, ``BBoxes.json``, ``answers/``.

    R2R paths are shortest paths of 3 to 6 edges (fewer on small grids) with 3 instructions each; the test split
    keeps only the start viewpoint and no distance in ``tasks/`` and its full entries in ``answers/``. Each scan
    has ``rows`` objects, each visible from the viewpoint it stands at and that viewpoint's neighbours; REVERIE
    paths lead to the object's viewpoint. Returns the scan ids. The same arguments write the same bytes.
    """
    rng = np.random.default_rng(seed)
    paths = WorldPaths(root)
    scans = [f"toy{k:08d}" for k in range(n_scans)]
    graphs, bboxes, objects = {}, {}, {}
    for scan in scans:
        nodes = grid_connectivity(scan, rows, cols, spacing, rng)
        write_connectivity(paths.connectivity(scan), nodes)
        graphs[scan] = graph = ScanGraph.from_nodes(scan, nodes)
        for vp in graph.ids:
            bboxes[(scan, vp)] = {}
        objects[scan] = []
        for obj_id, at in enumerate(rng.choice(len(graph), size=rows, replace=False).tolist()):
            name = _THINGS[obj_id % len(_THINGS)]
            objects[scan].append((obj_id, name, at))
            for view, vp in enumerate([at] + graph.neighbours(at).tolist()):
                bboxes[(scan, graph.ids[vp])][obj_id] = BBoxEntry(name, [12 + view], [[10.0, 20.0, 30.0, 40.0]])
    write_scans_txt(paths.connectivity_dir / "scans.txt", scans)
    write_bboxes(paths.bboxes, bboxes)
    longest = max(1, min(6, rows + cols - 2))
    shortest = min(3, longest)
    path_id = 0
    for split in splits:
        r2r, reverie = [], []
        for scan in scans:
            graph = graphs[scan]
            for walk in _sample_paths(graph, rng, paths_per_split, shortest, longest):
                vps = [graph.ids[i] for i in walk]
                heading = float(rng.uniform(0, 2 * np.pi))
                texts = [_instruction(rng, 1 + len(walk) // 3) for _ in range(3)]
                r2r.append(R2RItem(path_id=path_id, scan=scan, path=vps, heading=heading, instructions=texts,
                                   distance=graph.path_length(walk)))
                path_id += 1
            for obj_id, name, at in objects[scan]:
                far = np.flatnonzero(np.isfinite(graph.dist[at]) & (graph.dist[at] > 1.5 * spacing))
                start = int(far[rng.integers(len(far))]) if len(far) else int(graph.neighbours(at)[0])
                walk = graph.shortest_path(start, at)
                vps = [graph.ids[i] for i in walk]
                room = _ROOMS[rng.integers(len(_ROOMS))]
                reverie.append(ReverieItem(
                    path_id=path_id, scan=scan, path=vps, heading=float(rng.uniform(0, 6.28)),
                    instructions=[f"go to the {room} and touch the {name}", f"find the {name} near the {room}"],
                    distance=graph.path_length(walk), obj_id=obj_id, id=f"{path_id}_{obj_id}",
                    instructions_l=[f"walk to the {room} , then find the {name} and touch it"],
                ))
                path_id += 1
        if split == "test":  # the official form in tasks/, the reference paths in answers/ (as m3d2 synth)
            write_r2r(paths.answer("R2R", split), r2r)
            write_reverie(paths.answer("REVERIE", split), reverie)
            r2r, reverie = [hide_goal(it) for it in r2r], [hide_goal(it) for it in reverie]
        write_r2r(paths.task("R2R", split), r2r)
        write_reverie(paths.task("REVERIE", split), reverie)
    return scans


LINE_SCAN = "line0000000"


def line_viewpoint(i: int) -> str:
    return f"v{i}"


def write_line_world(root: str | os.PathLike, n: int = 6, spacing: float = 2.0) -> None:
    """A world whose metrics can be computed by hand: one scan ``line0000000`` of ``n`` viewpoints ``v0..v{n-1}``
    on the +x axis, ``spacing`` metres apart (``d(vi, vj) = spacing * |i - j|``), edges between neighbours.

    Tasks (split ``val_seen``): R2R path 0 = ``v0 v1 v2 v3`` (2 instructions, ids ``0_0``, ``0_1``), heading pi/2
    (facing +x); REVERIE path 1 = ``v0 .. v3`` targeting object 7 (visible from ``v3`` and ``v4``; object 8 is
    visible from ``v1`` only), instruction id ``1_7_0``.
    """
    paths = WorldPaths(root)
    nodes = []
    for i in range(n):
        pose = np.eye(4)
        pose[:3, 3] = (spacing * i, 0.0, 1.5)
        links = [abs(i - j) == 1 for j in range(n)]
        nodes.append(ConnectivityNode(line_viewpoint(i), pose, True, links, links, 1.5))
    write_connectivity(paths.connectivity(LINE_SCAN), nodes)
    write_scans_txt(paths.connectivity_dir / "scans.txt", [LINE_SCAN])
    ref = [line_viewpoint(i) for i in range(4)]
    write_r2r(paths.task("R2R", "val_seen"), [R2RItem(0, LINE_SCAN, ref, float(np.pi / 2), ["walk east", "go on"],
                                                        3 * spacing)])
    write_reverie(paths.task("REVERIE", "val_seen"), [ReverieItem(
        1, LINE_SCAN, ref, float(np.pi / 2), ["find the lamp"], 3 * spacing, obj_id=7, id="1_7")])
    box = [[0.0, 0.0, 10.0, 10.0]]
    bboxes = {(LINE_SCAN, line_viewpoint(i)): {} for i in range(n)}
    bboxes[(LINE_SCAN, "v3")][7] = BBoxEntry("lamp", [14], box)
    bboxes[(LINE_SCAN, "v4")][7] = BBoxEntry("lamp", [20], box)
    bboxes[(LINE_SCAN, "v5")][7] = BBoxEntry("lamp", [], [])  # listed but not visible: not a goal
    bboxes[(LINE_SCAN, "v1")][8] = BBoxEntry("cup", [13], box)
    write_bboxes(paths.bboxes, bboxes)
