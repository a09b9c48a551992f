"""One scan's navigation graph: included viewpoints, edges, all-pairs shortest paths (computed once).

Headings follow Matterport3DSimulator: heading 0 faces +y and grows clockwise towards +x
(``heading = atan2(dx, dy)``), elevation is positive up (``atan2(dz, hypot(dx, dy))``), radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from m3d2.io.connectivity import ConnectivityNode, nav_graph


def heading_elevation(delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading and elevation (radians, simulator convention) of (..., 3) world direction vectors."""
    delta = np.asarray(delta, dtype=np.float64)
    dx, dy, dz = delta[..., 0], delta[..., 1], delta[..., 2]
    return np.arctan2(dx, dy), np.arctan2(dz, np.hypot(dx, dy))


def wrap_angle(angle) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True, eq=False)
class ScanGraph:
    """The nav graph of one scan, indexed ``0..N-1`` in connectivity-file order of the included viewpoints.

    ``positions`` (N, 3) world camera centres (metres); ``dist`` (N, N) shortest-path distances (metres,
    ``inf`` between disconnected parts); ``pred`` (N, N) Dijkstra predecessors (``pred[a, b]`` is the node
    before ``b`` on the path from ``a``; -9999 where none). Neighbours are stored CSR-style:
    ``nbr_idx[nbr_ptr[i]:nbr_ptr[i+1]]`` (ascending) with the absolute heading, elevation and length of each
    edge seen from ``i``; ``adjacency[i]`` maps each neighbour of ``i`` to its position in those arrays.
    """

    scan: str
    ids: tuple[str, ...]
    index: dict[str, int]
    positions: np.ndarray
    dist: np.ndarray
    pred: np.ndarray
    nbr_ptr: np.ndarray
    nbr_idx: np.ndarray
    nbr_heading: np.ndarray
    nbr_elevation: np.ndarray
    nbr_length: np.ndarray
    adjacency: tuple[dict[int, int], ...]

    @classmethod
    def from_nodes(cls, scan: str, nodes: list[ConnectivityNode]) -> ScanGraph:
        return cls.from_networkx(scan, nav_graph(nodes))

    @classmethod
    def from_networkx(cls, scan: str, graph: nx.Graph) -> ScanGraph:
        """Build from a graph whose nodes carry ``position`` and edges ``weight`` (see ``m3d2.io.connectivity``)."""
        ids = tuple(graph.nodes)
        index = {vp: i for i, vp in enumerate(ids)}
        n = len(ids)
        positions = np.array([graph.nodes[vp]["position"] for vp in ids], dtype=np.float64).reshape(n, 3)
        weights = nx.to_scipy_sparse_array(graph, nodelist=ids, weight="weight", format="csr")
        weights = csr_array(weights, dtype=np.float64)
        weights.sort_indices()
        dist, pred = dijkstra(weights, directed=False, return_predecessors=True)
        ptr, idx = weights.indptr.astype(np.int64), weights.indices.astype(np.int64)
        src = np.repeat(np.arange(n), np.diff(ptr))
        heading, elevation = heading_elevation(positions[idx] - positions[src])
        adjacency = tuple({int(idx[k]): k for k in range(ptr[i], ptr[i + 1])} for i in range(n))
        return cls(
            scan=scan, ids=ids, index=index, positions=positions, dist=dist, pred=pred.astype(np.int64),
            nbr_ptr=ptr, nbr_idx=idx, nbr_heading=heading, nbr_elevation=elevation,
            nbr_length=np.asarray(weights.data, dtype=np.float64), adjacency=adjacency,
        )

    def __len__(self) -> int:
        return len(self.ids)

    def neighbours(self, i: int) -> np.ndarray:
        """Indices of the viewpoints adjacent to ``i`` (ascending)."""
        return self.nbr_idx[self.nbr_ptr[i] : self.nbr_ptr[i + 1]]

    def has_edge(self, i: int, j: int) -> bool:
        return j in self.adjacency[i]

    def shortest_path(self, a: int, b: int) -> list[int]:
        """Node indices of the shortest path from ``a`` to ``b`` (both included); [] if unreachable."""
        if a == b:
            return [a]
        if not np.isfinite(self.dist[a, b]):
            return []
        path = [b]
        while path[-1] != a:
            path.append(int(self.pred[a, path[-1]]))
        return path[::-1]

    def path_length(self, path: list[int]) -> float:
        """Sum of ``dist`` over consecutive nodes, added left to right (the order Dijkstra adds them in)."""
        return float(sum(self.dist[path[:-1], path[1:]].tolist()))

    def indices(self, viewpoints) -> list[int]:
        """Indices of viewpoint ids (KeyError for an id not in the graph)."""
        return [self.index[vp] for vp in viewpoints]
