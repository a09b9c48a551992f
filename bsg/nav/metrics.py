"""Navigation metrics as pure functions of a shortest-distance matrix and index paths (no I/O).

``dist`` is the (N, N) shortest-path distance matrix of one scan (metres); paths are sequences of node indices.
The margin is 3.0 m. Formulas (the official R2R / R4R evaluators and DUET's REVERIE one; SPL's L: see below):

- NE = d(last, goal); SR = [NE < margin]; OSR = [min over the path of d(v, goal) < margin]
- TL = sum of d over consecutive viewpoints; SPL = SR * L / max(TL, L, 0.01) with L = d(start, goal)
- nDTW = exp(-DTW(P, R) / (margin |R|)) with DTW cost d(p_i, r_j); SDTW = SR * nDTW
- CLS = PC * LS: PC = mean over r in R of exp(-min_p d(r, p) / margin), EPL = PC * L(R),
  LS = EPL / (EPL + |EPL - L(P)|)
- REVERIE: SR = [last in goal set], OSR = [any path viewpoint in goal set], RGS = [predicted object == target],
  RGSPL = RGS * L / max(TL, L, 0.01)

``L`` is d(start, goal), the shortest-path distance of SPL's definition (Anderson et al. 2018, "On Evaluation of
Embodied Navigation Agents"). VLN-DUET's ``_eval_item`` (``map_nav_src/r2r/env.py``, which DUET also runs on R4R,
and ``map_nav_src/reverie/env.py``) computes ``success * gt_lengths / max(trajectory_lengths, gt_lengths, 0.01)``
with ``gt_lengths`` the reference path's length (d summed over consecutive reference viewpoints): the same number
where the reference path is a shortest path (R2R, REVERIE), a larger one on R4R, whose joined reference paths are
longer than d(start, goal). So on R4R DUET's rule gives an SPL at least this one, and a joined path that ends where
it started (``L = 0`` here, so SPL 0 however the agent walks) scores above 0 under it. Any ``L`` below 1 cm is
divided by 0.01 under both. One case the official code leaves to float rounding is fixed here: the ratio is 1 when
``TL`` equals ``L >= 0.01`` up to rounding (two equally short paths summed in different orders). LS is 1 when ``EPL``
and ``L(P)`` are both 0.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence

import numpy as np

MARGIN = 3.0
SPL_MIN_LENGTH = 0.01  # metres: the floor of the official SPL denominator max(TL, L, 0.01)
_REL_TOL = 1e-9


def collapse_repeats(path: Sequence) -> list:
    """Drop consecutive repeats (turning in place): ``[a, a, b, b, a] -> [a, b, a]``."""
    out: list = []
    for v in path:
        if not out or out[-1] != v:
            out.append(v)
    return out


def path_length(dist: np.ndarray, path: Sequence[int]) -> float:
    """TL: sum of ``dist`` over consecutive nodes (metres), added left to right."""
    path = list(path)
    return float(sum(dist[path[:-1], path[1:]].tolist())) if len(path) > 1 else 0.0


def navigation_error(dist: np.ndarray, path: Sequence[int], goal: int) -> float:
    """NE: distance from the last node to the goal (metres)."""
    return float(dist[path[-1], goal])


def oracle_error(dist: np.ndarray, path: Sequence[int], goal: int) -> float:
    """Distance from the path's closest node to the goal (metres)."""
    return float(np.min(dist[list(path), goal]))


def success(error: float, margin: float = MARGIN) -> float:
    """SR (or OSR from the oracle error): 1.0 when the error is below the margin."""
    return float(error < margin)


def efficiency(shortest: float, length: float) -> float:
    """``shortest / max(length, shortest, 0.01)`` (see the module docstring for whose rule): 0 when
    ``shortest`` is 0, 1 when ``length`` only exceeds ``shortest >= 0.01`` by float rounding."""
    denominator = max(length, shortest, SPL_MIN_LENGTH)
    if shortest >= SPL_MIN_LENGTH and math.isclose(denominator, shortest, rel_tol=_REL_TOL):
        return 1.0
    return shortest / denominator


def spl(succeeded: float, shortest: float, length: float) -> float:
    """SPL of one episode: success weighted by ``shortest / max(length, shortest, 0.01)`` (0 when the reference
    path starts at its goal, as in the official evaluators)."""
    return float(succeeded) * efficiency(shortest, length)


def dtw(dist: np.ndarray, prediction: Sequence[int], reference: Sequence[int]) -> float:
    """Dynamic time warping cost between two node paths with cost ``dist[p_i, r_j]`` (metres)."""
    cost = dist[np.ix_(list(prediction), list(reference))].tolist()  # (P, R)
    r = len(reference)
    prev = [0.0] + [math.inf] * r
    for row in cost:
        cur = [math.inf] * (r + 1)
        for j in range(1, r + 1):
            cur[j] = row[j - 1] + min(prev[j], cur[j - 1], prev[j - 1])
        prev = cur
    return prev[r]


def ndtw(dist: np.ndarray, prediction: Sequence[int], reference: Sequence[int], margin: float = MARGIN) -> float:
    """Normalised DTW in (0, 1]: ``exp(-DTW / (margin * |R|))``."""
    return float(np.exp(-dtw(dist, prediction, reference) / (margin * len(reference))))


def cls(dist: np.ndarray, prediction: Sequence[int], reference: Sequence[int], margin: float = MARGIN) -> float:
    """Coverage weighted by length score in [0, 1]."""
    coverage = float(np.mean(np.exp(-dist[np.ix_(list(reference), list(prediction))].min(axis=1) / margin)))
    expected = coverage * path_length(dist, reference)
    gap = abs(expected - path_length(dist, prediction))
    score = 1.0 if expected + gap == 0 else expected / (expected + gap)
    return coverage * score


def score_path(dist: np.ndarray, prediction: Sequence[int], reference: Sequence[int],
               goal_set: Collection[int] | None = None, margin: float = MARGIN) -> dict[str, float]:
    """All path metrics of one episode: ``ne, sr, osr, spl, tl, ndtw, sdtw, cls`` (+ ``oracle_error``).

    ``prediction`` and ``reference`` start at the same node; consecutive repeats in ``prediction`` should be
    collapsed by the caller (:func:`collapse_repeats`). With ``goal_set`` (REVERIE) success means stopping in the
    set and oracle success visiting it; NE stays the distance to the reference goal.
    """
    goal = reference[-1]
    ne = navigation_error(dist, prediction, goal)
    oe = oracle_error(dist, prediction, goal)
    if goal_set is None:
        sr, osr = success(ne, margin), success(oe, margin)
    else:
        sr, osr = float(prediction[-1] in goal_set), float(any(v in goal_set for v in prediction))
    tl = path_length(dist, prediction)
    shortest = float(dist[reference[0], goal])
    nd = ndtw(dist, prediction, reference, margin)
    return {"ne": ne, "oracle_error": oe, "sr": sr, "osr": osr, "spl": spl(sr, shortest, tl), "tl": tl,
            "ndtw": nd, "sdtw": sr * nd, "cls": cls(dist, prediction, reference, margin)}


def grounding(pred_obj_id, obj_id, shortest: float, length: float) -> dict[str, float]:
    """REVERIE remote grounding: ``rgs`` = [predicted object == target], ``rgspl`` = rgs * efficiency."""
    rgs = float(pred_obj_id is not None and str(pred_obj_id) == str(obj_id))
    return {"rgs": rgs, "rgspl": rgs * efficiency(shortest, length)}
