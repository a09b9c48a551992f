"""Navigation metrics: hand-computed cases on a line graph, the official doctest values, degenerate cases."""

import math

import networkx as nx
import numpy as np
import pytest

from bsg.nav.metrics import (
    cls,
    collapse_repeats,
    dtw,
    efficiency,
    grounding,
    ndtw,
    path_length,
    score_path,
    spl,
)

# six viewpoints on a line, 2 m apart: d(i, j) = 2 |i - j|
LINE = 2.0 * np.abs(np.subtract.outer(np.arange(6), np.arange(6))).astype(float)
REF = [0, 1, 2, 3]  # goal 6 m from the start


def test_stop_short():
    """Stop after one edge: 4 m from the goal (fails the 3 m margin)."""
    s = score_path(LINE, [0, 1], REF)
    assert s["ne"] == 4.0 and s["sr"] == 0.0 and s["osr"] == 0.0 and s["tl"] == 2.0 and s["spl"] == 0.0
    # DTW: p0 -> r0 (0); p1 -> r1 (0), r2 (2), r3 (4) => 6
    assert dtw(LINE, [0, 1], REF) == 6.0
    assert s["ndtw"] == pytest.approx(math.exp(-6 / (3 * 4)))
    assert s["sdtw"] == 0.0
    # coverage: r0, r1 reached; r2 2 m, r3 4 m from the path; EPL = PC * 6, L(P) = 2
    pc = (1 + 1 + math.exp(-2 / 3) + math.exp(-4 / 3)) / 4
    epl = pc * 6
    assert s["cls"] == pytest.approx(pc * epl / (epl + abs(epl - 2)))
    assert s["cls"] == pytest.approx(0.4567854, abs=1e-6)  # (0.694254 * 4.16552 / 6.33104) by hand


def test_overshoot():
    """One edge past the goal: success (2 m < 3 m), SPL = 6 / 8, nDTW pays the extra 2 m once."""
    s = score_path(LINE, [0, 1, 2, 3, 4], REF)
    assert (s["ne"], s["sr"], s["osr"], s["tl"]) == (2.0, 1.0, 1.0, 8.0)
    assert s["spl"] == 0.75
    assert s["ndtw"] == pytest.approx(math.exp(-2 / 12)) and s["sdtw"] == s["ndtw"]
    assert s["cls"] == pytest.approx(0.75)  # full coverage, LS = 6 / (6 + |6 - 8|)


def test_backtracking_detour():
    """0 1 0 1 2 3: reaches the goal with 4 m of detour; TL counts every edge."""
    s = score_path(LINE, [0, 1, 0, 1, 2, 3], REF)
    assert (s["ne"], s["sr"], s["tl"]) == (0.0, 1.0, 10.0)
    assert s["spl"] == pytest.approx(0.6)
    assert dtw(LINE, [0, 1, 0, 1, 2, 3], REF) == 2.0  # the return to v0 is matched to r1 (or v1 to r0)
    assert s["cls"] == pytest.approx(0.6)


def test_oracle_error_and_osr():
    """Passing within 3 m of the goal and walking away: OSR 1, SR 0."""
    s = score_path(LINE, [0, 1, 2, 1, 0], REF)
    assert s["oracle_error"] == 2.0 and s["osr"] == 1.0 and s["sr"] == 0.0 and s["ne"] == 6.0


def test_perfect_path_gives_exact_ones():
    s = score_path(LINE, REF, REF)
    assert (s["sr"], s["osr"], s["spl"], s["ndtw"], s["sdtw"], s["cls"], s["ne"]) == (1, 1, 1, 1, 1, 1, 0)


def test_reverie_goal_set_and_grounding():
    goals = {3, 4}
    s = score_path(LINE, [0, 1, 2, 3, 4], REF, goal_set=goals)
    assert s["sr"] == 1.0 and s["osr"] == 1.0 and s["ne"] == 2.0
    g = grounding(7, 7, 6.0, s["tl"])
    assert g == {"rgs": 1.0, "rgspl": 0.75}
    assert grounding("7", 7, 6.0, 6.0)["rgs"] == 1.0  # compared as strings, as DUET does
    assert grounding(8, 7, 6.0, 6.0) == {"rgs": 0.0, "rgspl": 0.0}
    # stopping at v2, 2 m from v3, is a navigation success for R2R but not for REVERIE (v2 sees no target)
    s2 = score_path(LINE, [0, 1, 2], REF, goal_set=goals)
    assert s2["sr"] == 0.0 and score_path(LINE, [0, 1, 2], REF)["sr"] == 1.0
    assert score_path(LINE, [0, 1, 2, 3, 2], REF, goal_set=goals)["osr"] == 1.0


def test_official_doctests_dtw_and_cls():
    """The doctest values of google-research r4r dtw.py and cls.py (unit-weight grid graph)."""
    graph = nx.grid_graph([3, 4])
    nodes = list(graph.nodes)
    idx = {v: i for i, v in enumerate(nodes)}
    lengths = dict(nx.all_pairs_shortest_path_length(graph))
    dist = np.array([[lengths[a][b] for b in nodes] for a in nodes], dtype=float)

    def p(seq):
        return [idx[v] for v in seq]

    prediction = p([(0, 0), (1, 0), (2, 0), (3, 0)])
    reference = p([(0, 0), (1, 0), (2, 1), (3, 2)])
    assert dtw(dist, prediction, reference) == 3.0
    assert ndtw(dist, prediction, reference) == pytest.approx(0.77880078307140488)
    ref6 = p([(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (3, 2)])
    other = p([(0, 0), (0, 1), (1, 1), (2, 1), (3, 1), (3, 2)])
    assert cls(dist, ref6, ref6) == pytest.approx(1.0)
    assert cls(dist, ref6, other) == pytest.approx(0.81994915125863865)
    assert cls(dist, ref6, p([(0, 1), (1, 1), (2, 1), (3, 1)])) == pytest.approx(0.44197196102702557)


def test_efficiency_rounding_and_degenerate_cases():
    assert efficiency(0.3, 0.1 + 0.2) == 1.0  # equal up to summation order
    assert efficiency(3.0, 6.0) == 0.5
    assert efficiency(0.0, 2.0) == 0.0
    assert spl(0.0, 3.0, 3.0) == 0.0


def test_spl_follows_the_official_floor_when_the_reference_starts_at_its_goal():
    # official: success * L / max(TL, L, 0.01); a path that starts at its goal has L = 0, so SPL 0
    assert spl(1.0, 0.0, 0.0) == 0.0 and spl(1.0, 0.0, 4.0) == 0.0
    assert efficiency(0.0, 0.0) == 0.0
    assert efficiency(0.005, 0.005) == pytest.approx(0.5)  # L below 1 cm is divided by 0.01
    assert efficiency(0.01, 0.01) == 1.0
    assert grounding(7, 7, 0.0, 0.0) == {"rgs": 1.0, "rgspl": 0.0}
    assert cls(LINE, [2], [2]) == 1.0  # both lengths 0


def test_helpers():
    assert collapse_repeats(["a", "a", "b", "b", "a"]) == ["a", "b", "a"]
    assert path_length(LINE, [3]) == 0.0
    assert path_length(LINE, [0, 2, 5]) == 10.0
    # DTW is symmetric in its arguments for a symmetric cost
    assert dtw(LINE, [0, 1, 3], [0, 2, 3]) == dtw(LINE, [0, 2, 3], [0, 1, 3])
