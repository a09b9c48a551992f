"""The topological map an agent builds online (DUET's graph, the BSG's node set): one per episode.

Nodes are the viewpoints the agent has visited and the candidates it has observed from them; edges are those seen
from visited nodes (with their lengths). A node's features are the mean of its observations (nodes observed several
times average, as the paper and DUET do), per branch: ``pano`` for the panoramic branch, ``bsg`` for the BSG branch.

The observations themselves live in a :class:`FeatureBank` shared by the maps of a batch (one tensor of rows per
step, with gradients, so a rollout's loss reaches every step that observed a node); a map records, per branch, the
(bank row, node) pair of each observation in order. :func:`node_features` and :func:`batch_distances` read a batch
of maps at once (a few gathers and means, one shortest-path call), with the values of the per-map reads
:meth:`TopoMap.features` and :meth:`TopoMap.distances`.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

BRANCHES = ("pano", "bsg")


class FeatureBank:
    """The observed node features of a rollout: (R_t, D) rows added per step, addressed by global row ids."""

    def __init__(self):
        self._chunks: list[torch.Tensor] = []
        self._all: torch.Tensor | None = None
        self.size = 0

    def add(self, rows: torch.Tensor) -> int:
        """Append (R, D) ``rows``; the global id of the first."""
        first = self.size
        self._chunks.append(rows)
        self.size += rows.shape[0]
        self._all = None
        return first

    def rows(self) -> torch.Tensor:
        """(size, D) every row so far (one concatenation per step, whatever the number of reads)."""
        if self._all is None:
            self._all = self._chunks[0] if len(self._chunks) == 1 else torch.cat(self._chunks)
        return self._all


class TopoMap:
    """The map of one episode; node 0 of every array is the first node added (the start)."""

    def __init__(self):
        self.ids: list[str] = []
        self.index: dict[str, int] = {}
        self.positions: list[np.ndarray] = []
        self.visited: list[bool] = []
        self.last_step: list[int] = []  # the step the node was last visited (0 when never)
        self.obs_rows: dict[str, list[np.ndarray]] = {b: [] for b in BRANCHES}  # bank rows of the observations
        self.obs_nodes: dict[str, list[np.ndarray]] = {b: [] for b in BRANCHES}  # their nodes (per call)
        self.stop_scores: dict[str, float] = {}
        self._edges: dict[tuple[int, int], float] = {}
        self._edge_i: list[int] = []  # the edges in insertion order (i < j), for the batched distances
        self._edge_j: list[int] = []
        self._edge_w: list[float] = []
        self._graph_index: tuple[object, list[int]] | None = None

    def __len__(self) -> int:
        return len(self.ids)

    def node(self, vp: str, position) -> int:
        """The index of ``vp``, added (unvisited, no features) when new."""
        i = self.index.get(vp)
        if i is None:
            i = self.index[vp] = len(self.ids)
            self.ids.append(vp)
            self.positions.append(np.asarray(position, dtype=np.float64))
            self.visited.append(False)
            self.last_step.append(0)
        return i

    def visit(self, vp: str, position, step: int, candidates, cand_positions) -> tuple[int, list[int]]:
        """Mark ``vp`` visited at ``step``, add its candidates and the edges to them; (node, candidate nodes)."""
        i = self.node(vp, position)
        self.visited[i], self.last_step[i] = True, step
        cands = []
        for c, p in zip(candidates, cand_positions):
            j = self.node(c, p)
            key = (min(i, j), max(i, j))
            if key not in self._edges:  # a seen edge keeps its length (the nodes' positions never change)
                w = self._edges[key] = float(np.linalg.norm(self.positions[i] - self.positions[j]))
                self._edge_i.append(key[0])
                self._edge_j.append(key[1])
                self._edge_w.append(w)
            cands.append(j)
        return i, cands

    def observe(self, branch: str, nodes, rows) -> None:
        """Record that ``nodes`` were observed with the features of bank ``rows`` (same order)."""
        nodes, rows = np.asarray(nodes, dtype=np.int64).ravel(), np.asarray(rows, dtype=np.int64).ravel()
        if len(nodes) != len(rows):
            raise ValueError(f"observe: {len(nodes)} nodes, {len(rows)} rows")
        self.obs_nodes[branch].append(nodes)
        self.obs_rows[branch].append(rows)

    def observations(self, branch: str) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, bank rows) of every observation of ``branch`` so far, in order."""
        nodes, rows = self.obs_nodes[branch], self.obs_rows[branch]
        if len(nodes) != 1:  # keep the concatenation: the next call only joins what came since
            nodes[:] = [np.concatenate(nodes) if nodes else np.zeros(0, dtype=np.int64)]
            rows[:] = [np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)]
        return nodes[0], rows[0]

    def features(self, branch: str, bank: FeatureBank) -> torch.Tensor:
        """(N, D) the mean of each node's observed features (every node has at least one once observed)."""
        return node_features([self], branch, bank, len(self))[0]

    @property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 node pairs (i < j) of the edges seen so far, in the order seen."""
        return np.stack([self._edge_i, self._edge_j], axis=-1).astype(np.int64).reshape(-1, 2)

    def distances(self) -> np.ndarray:
        """(N, N) shortest-path lengths through the edges seen so far (metres, inf between unconnected nodes)."""
        return batch_distances([self], len(self))[0]

    def graph_indices(self, graph) -> np.ndarray:
        """(N,) the index of every node in ``graph`` (a :class:`~bsg.nav.graph.ScanGraph`), extended as nodes come."""
        if self._graph_index is None or self._graph_index[0] is not graph:
            self._graph_index = (graph, [])
        cache = self._graph_index[1]
        cache.extend(graph.index[vp] for vp in self.ids[len(cache) :])
        return np.asarray(cache, dtype=np.int64)


def node_features(maps: list[TopoMap], branch: str, bank: FeatureBank, n: int) -> torch.Tensor:
    """(A, n, D) each map's node features (observations averaged; rows past a map's nodes are 0).

    The nodes are grouped by their number of observations m: one gather of a group's (nodes, m) rows (each node's
    in the order observed) and one mean over m per group, the same reduction, value for value, as stacking each
    node's observations and taking their mean (a scatter-add would sum in another order for some widths D)."""
    rows = bank.rows()
    obs = [m.observations(branch) for m in maps]
    src = np.concatenate([r for _, r in obs])
    dst = np.concatenate([nodes + i * n for i, (nodes, _) in enumerate(obs)])
    order = np.argsort(dst, kind="stable")  # by node, each node's observations in the order recorded
    src, dst = src[order], dst[order]
    counts = np.bincount(dst, minlength=len(maps) * n)
    starts = np.cumsum(counts) - counts
    dev = rows.device
    keys, means = [], []
    for m in np.unique(counts[counts > 0]):
        nodes = np.flatnonzero(counts == m)
        idx = src[starts[nodes][:, None] + np.arange(m)]  # (nodes, m) bank rows
        keys.append(nodes)
        means.append(rows.index_select(0, torch.as_tensor(idx.ravel(), device=dev)).view(len(nodes), m, -1).mean(1))
    out = rows.new_zeros(len(maps) * n, rows.shape[1]).index_copy(
        0, torch.as_tensor(np.concatenate(keys), device=dev), torch.cat(means)
    )
    return out.view(len(maps), n, rows.shape[1])


def batch_distances(maps: list[TopoMap], n: int) -> np.ndarray:
    """(A, n, n) each map's shortest-path lengths through its seen edges (metres; inf between unconnected nodes and
    for padding), by one Dijkstra over the block-diagonal union of the maps (a search never leaves its block).

    Edges shorter than 1 micrometre count as 1 micrometre (a zero would read as no edge)."""
    sizes = np.array([len(m) for m in maps], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    ei = np.concatenate([np.asarray(m._edge_i, dtype=np.int64) + o for m, o in zip(maps, offsets)])
    ej = np.concatenate([np.asarray(m._edge_j, dtype=np.int64) + o for m, o in zip(maps, offsets)])
    w = np.maximum(np.concatenate([np.asarray(m._edge_w, dtype=np.float64) for m in maps]), 1e-6)
    total = int(sizes.sum())
    # the symmetric adjacency (both directions of every edge) as a CSR matrix built directly, rows sorted
    src, dst, w = np.concatenate([ei, ej]), np.concatenate([ej, ei]), np.concatenate([w, w])
    order = np.lexsort((dst, src))
    indptr = np.zeros(total + 1, dtype=np.int32)
    np.cumsum(np.bincount(src, minlength=total), out=indptr[1:])
    graph = csr_matrix((w[order], dst[order].astype(np.int32), indptr), shape=(total, total))
    dist = dijkstra(graph, directed=True)  # symmetric: the undirected distances
    local = np.arange(n)
    idx = offsets[:, None] + np.minimum(local[None], sizes[:, None] - 1)  # (A, n), padding repeats the last node
    out = dist[idx[:, :, None], idx[:, None, :]]
    real = local[None] < sizes[:, None]
    out[~(real[:, :, None] & real[:, None, :])] = np.inf
    return out
