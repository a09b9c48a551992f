"""The BEV Scene Graph operations of the paper (sec. 3.1-3.2) as pure functions on the world-aligned BEV grid.

The BEV grid of a viewpoint is world-aligned and centred on it (the ego frame's axes are the world's): cell ``i``
has the ego offset ``cell_centres[i]`` (metres) from the viewpoint. A node at world position ``p`` seen from the
viewpoint at ``o`` sits at the ego offset ``p - o``.

- :func:`nearest_cells`: the |Omega^n| cells nearest to an offset (Eq. 3's neighbourhood; ties by cell index).
- :func:`node_embeddings`: Eq. 3, the mean of those cells' features.
- :func:`pooling_weights`: Eq. 7-8, the truncated, normalised bivariate Gaussian N(0, diag(var)) of the offset
  between each neighbourhood cell centre and the candidate, or uniform weights. The unit of the offsets is metres
  by default: Eq. 8 defines (dx, dy) as the relative *coordinates* of a cell centre to the node, and cell centres
  and node positions are metric ego coordinates; ``unit="cell"`` divides them by the cell size first.
- :func:`overlap_masks`: Omega^o of Eq. 2: which cells of the new grid lie inside the old grid's extent and which
  old cells lie inside the new grid's, given the shift between the two viewpoints (a shift of the grid, since both
  grids are world-aligned).
- :func:`backtrack`: Eq. 9 (DUET's rule) mapping local candidate scores into the map's node space.
"""

from __future__ import annotations

import numpy as np
import torch


def nearest_cells(cell_centres: np.ndarray, offsets: np.ndarray, n: int) -> np.ndarray:
    """(..., n) indices of the ``n`` cells whose centres are nearest to each (..., 2) ego offset (stable ties)."""
    d = np.linalg.norm(np.asarray(offsets, dtype=np.float64)[..., None, :] - cell_centres[None, :, :], axis=-1)
    return np.argsort(d, axis=-1, kind="stable")[..., :n]


def node_embeddings(bev: torch.Tensor, cell_centres: np.ndarray, offsets: np.ndarray, n: int) -> torch.Tensor:
    """Eq. 3: (K, D) means of the ``n`` nearest cells of ``bev`` (Q, D) to each of the (K, 2) ego offsets."""
    idx = torch.as_tensor(nearest_cells(cell_centres, offsets, n), device=bev.device)
    return bev[idx].mean(dim=-2)


def pooling_weights(
    cell_centres: np.ndarray, offsets: np.ndarray, n: int, kind: str = "gaussian", var: float = 2.0, unit: str = "m"
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7-8: (K, n) cell indices and (K, n) weights summing to 1 per candidate.

    ``kind`` gaussian: w ~ exp(-(dx^2 + dy^2) / (2 var)) over the neighbourhood (the normalised, truncated
    N(0, diag(var))); uniform: 1 / n each. ``unit`` m (metres) or cell (offsets divided by the cell size)."""
    offsets = np.asarray(offsets, dtype=np.float64).reshape(-1, 2)
    idx = nearest_cells(cell_centres, offsets, n)
    if kind == "uniform":
        return idx, np.full(idx.shape, 1.0 / n)
    delta = cell_centres[idx] - offsets[:, None, :]  # (K, n, 2)
    if unit == "cell":
        delta = delta / cell_size(cell_centres)
    logw = -(delta**2).sum(-1) / (2.0 * var)
    w = np.exp(logw - logw.max(axis=1, keepdims=True))
    return idx, w / w.sum(axis=1, keepdims=True)


def cell_size(cell_centres: np.ndarray) -> np.ndarray:
    """(2,) x and y spacing of a regular grid of cell centres."""
    xs, ys = np.unique(cell_centres[:, 0]), np.unique(cell_centres[:, 1])
    return np.array([np.diff(xs).mean() if len(xs) > 1 else 1.0, np.diff(ys).mean() if len(ys) > 1 else 1.0])


def grid_extent(cell_centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo (2,), hi (2,)) corners of the grid's extent, the union of its cells: centres +- half a cell."""
    half = cell_size(cell_centres) / 2
    return cell_centres.min(axis=0) - half, cell_centres.max(axis=0) + half


def overlap_masks(cell_centres: np.ndarray, shift: np.ndarray, extent=None) -> tuple[np.ndarray, np.ndarray]:
    """Omega^o for a move by ``shift`` (2,) metres (new viewpoint - old one): (new_in_old (Q,), old_in_new (Q,));
    for (..., 2) shifts, (..., Q) masks (one per shift).

    The grid's extent is the union of its cells (:func:`grid_extent`; pass it as ``extent`` to reuse it)."""
    lo, hi = grid_extent(cell_centres) if extent is None else extent
    shift = np.asarray(shift, dtype=np.float64)[..., None, :2]  # (..., 1, 2)
    new_in_old = np.all((cell_centres + shift >= lo) & (cell_centres + shift < hi), axis=-1)
    old_in_new = np.all((cell_centres - shift >= lo) & (cell_centres - shift < hi), axis=-1)
    return new_in_old, old_in_new


def backtrack(
    local: torch.Tensor, cand_node: torch.Tensor, cand_mask: torch.Tensor, cand_visited: torch.Tensor, num_nodes: int
) -> torch.Tensor:
    """Eq. 9 (DUET's backtracking merge): (B, 1 + K) local scores [stop, candidates] -> (B, 1 + N) map scores.

    ``cand_node`` (B, K) is each candidate's map node index (1-based: 0 is the stop slot), ``cand_mask`` (B, K) the
    real candidates, ``cand_visited`` (B, K) those already visited. Stop keeps the local stop score; a map node that
    is an unvisited candidate gets its own local score; every other node gets the sum of the local scores of the
    visited candidates (the agent would backtrack through them). Visited nodes are left to the caller to mask."""
    cand = local[:, 1:] * cand_mask
    back = (cand * (cand_visited & cand_mask)).sum(dim=1, keepdim=True)  # (B, 1)
    out = back.expand(-1, 1 + num_nodes).clone()
    out[:, 0] = local[:, 0]
    direct = cand_mask & ~cand_visited
    b, k = torch.nonzero(direct, as_tuple=True)
    out[b, cand_node[b, k]] = cand[b, k]
    return out
