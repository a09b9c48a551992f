"""The Matterport3DSimulator-style navigation graph of a generated house (connectivity json content).

``visible[i][j]``: the straight line between the two camera centres is free. ``unobstructed[i][j]``:
visible, at most ``max_edge`` metres apart, and a body could walk it (rays at knee and hip height, and
left and right of the centre line, are free too) and, with ``prune``, not a shortcut past a third viewpoint
(see :func:`prune_shortcuts`). ``included``: the node is in the largest connected component of the
unobstructed graph.
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from m3d2.geometry import rotation_z
from m3d2.io.connectivity import ConnectivityNode
from m3d2.synth.render import Renderer


def segment_clear(renderer: Renderer, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) True where the open segments a[i] -> b[i] (N, 3) hit no geometry."""
    d = b - a
    rays = np.concatenate([a, d], axis=1).astype(np.float32)
    t, _, _ = renderer.cast(rays)
    return ~(t < 1.0 - 1e-4)


def prune_shortcuts(edges: np.ndarray, positions: np.ndarray, ratio: float) -> np.ndarray:
    """The (N, N) symmetric edge mask without the shortcuts: edge a-b is dropped when some viewpoint c joined to
    both is closer to each of them than ``|ab| / ratio`` (``ratio`` = 1 is the relative neighbourhood graph's
    lune rule restricted to existing edges). A walk a -> c -> b remains, so connected components are kept."""
    dist = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
    keep = edges.copy()
    for a in range(len(positions)):
        via = edges[a][:, None] & edges  # (c, b): c joined to a and to b
        shorter = np.maximum(dist[a][:, None], dist) * ratio < dist[a][None, :]
        keep[a] &= ~(via & shorter).any(axis=0)
    return keep


def navigation_graph(
    renderer: Renderer, positions: np.ndarray, heights: np.ndarray, max_edge: float = 3.0, prune: float | None = None
):
    """Returns (visible (N, N) bool, unobstructed (N, N) bool, included (N,) bool). ``prune``: the ratio of
    :func:`prune_shortcuts` (None keeps every walkable pair)."""
    n = len(positions)
    i, j = np.triu_indices(n, k=1)
    a, b = positions[i], positions[j]
    visible = segment_clear(renderer, a, b)
    dist = np.linalg.norm(a - b, axis=1)
    walk = visible & (dist <= max_edge)
    floor_a = a - np.c_[np.zeros((len(a), 2)), heights[i]]
    floor_b = b - np.c_[np.zeros((len(b), 2)), heights[j]]
    d2 = (b - a)[:, :2]
    side = np.c_[-d2[:, 1], d2[:, 0], np.zeros(len(d2))]
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-9)
    for h, lateral in ((0.3, 0.0), (0.9, 0.0), (0.9, 0.22), (0.9, -0.22)):
        off = np.array([0, 0, h]) + lateral * side
        walk &= segment_clear(renderer, floor_a + off, floor_b + off)
    V = np.zeros((n, n), dtype=bool)
    U = np.zeros((n, n), dtype=bool)
    V[i, j] = V[j, i] = visible
    U[i, j] = U[j, i] = walk
    if prune is not None:
        U = prune_shortcuts(U, positions, prune)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from(zip(*np.nonzero(np.triu(U))))
    largest = max(nx.connected_components(g), key=lambda c: (len(c), -min(c))) if n else set()
    included = np.array([k in largest for k in range(n)])
    return V, U, included


def connectivity_nodes(
    names: list[str],
    positions: np.ndarray,
    heading_offsets: np.ndarray,
    heights: np.ndarray,
    visible: np.ndarray,
    unobstructed: np.ndarray,
    included: np.ndarray,
) -> list[ConnectivityNode]:
    """Connectivity entries: ``pose`` = skybox-to-world (a turn about +z by the rig's heading offset, then the
    camera centre); edges only between included nodes."""
    nodes = []
    for k, name in enumerate(names):
        pose = np.eye(4)
        pose[:3, :3] = rotation_z(heading_offsets[k])
        pose[:3, 3] = positions[k]
        unob = [bool(unobstructed[k, m] and included[k] and included[m]) for m in range(len(names))]
        nodes.append(
            ConnectivityNode(name, pose, bool(included[k]), [bool(v) for v in visible[k]], unob, float(heights[k]))
        )
    return nodes
