"""The topological map an agent builds online (DUET's graph, the BSG's node set): one per episode.

Nodes are the viewpoints the agent has visited and the candidates it has observed from them; edges are those seen
from visited nodes (with their lengths). Node features are kept as lists of tensors (with gradients, so a rollout's
loss reaches every step that observed a node) and averaged when read (nodes observed several times average, as the
paper and DUET do): ``pano`` for the panoramic branch, ``bsg`` for the BSG branch.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.sparse.csgraph import shortest_path


class TopoMap:
    """The map of one episode; node 0 of every array is the first node added (the start)."""

    def __init__(self):
        self.ids: list[str] = []
        self.index: dict[str, int] = {}
        self.positions: list[np.ndarray] = []
        self.visited: list[bool] = []
        self.last_step: list[int] = []  # the step the node was last visited (0 when never)
        self.feats: dict[str, list[list[torch.Tensor]]] = {"pano": [], "bsg": []}
        self.stop_scores: dict[str, float] = {}
        self._edges: dict[tuple[int, int], float] = {}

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
            for lists in self.feats.values():
                lists.append([])
        return i

    def visit(self, vp: str, position, step: int, candidates, cand_positions) -> tuple[int, list[int]]:
        """Mark ``vp`` visited at ``step``, add its candidates and the edges to them; (node, candidate nodes)."""
        i = self.node(vp, position)
        self.visited[i], self.last_step[i] = True, step
        cands = []
        for c, p in zip(candidates, cand_positions):
            j = self.node(c, p)
            self._edges[(min(i, j), max(i, j))] = float(np.linalg.norm(self.positions[i] - self.positions[j]))
            cands.append(j)
        return i, cands

    def add_feature(self, branch: str, node: int, feature: torch.Tensor) -> None:
        self.feats[branch][node].append(feature)

    def features(self, branch: str) -> torch.Tensor:
        """(N, D) the mean of each node's observed features (every node has at least one once observed)."""
        return torch.stack([torch.stack(f).mean(0) for f in self.feats[branch]])

    def distances(self) -> np.ndarray:
        """(N, N) shortest-path lengths through the edges seen so far (metres)."""
        n = len(self.ids)
        dense = np.zeros((n, n))
        for (i, j), w in self._edges.items():
            dense[i, j] = dense[j, i] = max(w, 1e-6)
        return shortest_path(dense, method="D", directed=False)
