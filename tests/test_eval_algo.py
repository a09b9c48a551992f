"""Matching and AP: hand-computed cases, invariances, and the loop-based mmdet3d reference."""

import math

import numpy as np
import pytest

from m3d2.eval.algo import average_precision, evaluate_detections, same_group_pairs, tp_errors
from m3d2.eval.reference import average_precision_reference, evaluate_class_reference

CLASSES = ("chair", "table", "sofa")
THRESHOLDS = (0.25, 0.5)


def cube(cx=0.0, cy=0.0, dx=1.0):
    return [cx, cy, 0.0, dx, 1.0, 1.0, 0.0]


def run(preds, gts, classes=CLASSES, thresholds=THRESHOLDS):
    """preds: (group, label, score, box); gts: (group, label, box). Returns {name: ClassMetrics}."""
    pb = np.array([p[3] for p in preds], float).reshape(-1, 7)
    gb = np.array([g[2] for g in gts], float).reshape(-1, 7)
    out = evaluate_detections(
        pb, np.array([p[2] for p in preds], float), np.array([p[1] for p in preds], int),
        np.array([p[0] for p in preds], int), gb, np.array([g[1] for g in gts], int),
        np.array([g[0] for g in gts], int), classes, thresholds,
    )  # fmt: skip
    return {c.name: c for c in out}


def test_perfect_predictions_give_exactly_one():
    gts = [(v, k % 3, cube(3.0 * k)) for v in range(4) for k in range(7)]
    preds = [(g, label, 1.0, b) for g, label, b in gts]
    for c in run(preds, gts).values():
        for m in c.by_threshold:
            assert m.ap == 1.0 and m.ar == 1.0


def test_one_of_two_found():
    gts = [(0, 0, cube(0)), (0, 0, cube(5))]
    m = run([(0, 0, 0.9, cube(0))], gts)["chair"].at(0.5)
    assert (m.ap, m.ar, m.n_tp, m.n_fp) == (0.5, 0.5, 1, 0)
    # a false positive ranked first halves the precision at the true positive: AP = 1/2 * 1/2
    m = run([(0, 0, 0.9, cube(9)), (0, 0, 0.8, cube(0))], gts)["chair"].at(0.5)
    assert m.ap == pytest.approx(0.25) and m.ar == 0.5
    assert m.precision == (0.5,) and m.recall == (0.5,)


def test_precision_envelope():
    # ranked TP, FP, TP: precision 1, 1/2, 2/3; envelope at the TPs 1 and 2/3 -> AP (1 + 2/3) / 2
    gts = [(0, 0, cube(0)), (0, 0, cube(5))]
    preds = [(0, 0, 0.9, cube(0)), (0, 0, 0.8, cube(9)), (0, 0, 0.7, cube(5))]
    m = run(preds, gts)["chair"].at(0.5)
    assert m.ap == pytest.approx(5 / 6, abs=1e-15) and m.ar == 1.0
    # FP, TP, TP: precision 0, 1/2, 2/3; envelope 2/3 at both TPs
    preds = [(0, 0, 0.9, cube(9)), (0, 0, 0.8, cube(0)), (0, 0, 0.7, cube(5))]
    assert run(preds, gts)["chair"].at(0.5).ap == pytest.approx(2 / 3, abs=1e-15)


def test_duplicates_are_false_positives():
    gts = [(0, 0, cube(0)), (0, 0, cube(5))]
    preds = [(0, 0, 0.9, cube(0)), (0, 0, 0.8, cube(0.05)), (0, 0, 0.7, cube(5))]
    m = run(preds, gts)["chair"].at(0.5)
    assert (m.n_tp, m.n_fp) == (2, 1)
    assert m.ap == pytest.approx(5 / 6, abs=1e-15)


def test_taken_box_does_not_fall_back_to_the_second_best():
    # Two GT side by side; the second prediction overlaps both but best matches the taken one: FP
    gts = [(0, 0, cube(0)), (0, 0, cube(1.0))]
    preds = [(0, 0, 0.9, cube(0)), (0, 0, 0.8, cube(0.3))]  # IoU with gt0 0.54, with gt1 0.18
    m = run(preds, gts, thresholds=(0.1,))["chair"].at(0.1)
    assert (m.n_tp, m.n_fp) == (1, 1)


def test_ties_in_score_keep_input_order():
    gts = [(0, 0, cube(0))]
    fp_first = [(0, 0, 0.5, cube(9)), (0, 0, 0.5, cube(0))]
    assert run(fp_first, gts)["chair"].at(0.5).ap == 0.5
    assert run(fp_first[::-1], gts)["chair"].at(0.5).ap == 1.0
    # two equal-score copies of the GT: the first in input order is the TP
    m = run([(0, 0, 0.5, cube(0)), (0, 0, 0.5, cube(0))], gts)["chair"].at(0.5)
    assert (m.ap, m.n_tp, m.n_fp) == (1.0, 1, 1)


def test_empty_predictions():
    c = run([], [(0, 0, cube(0)), (1, 2, cube(0))])
    assert c["chair"].at(0.25).ap == 0.0 and c["chair"].at(0.25).ar == 0.0 and c["chair"].n_pred == 0
    assert c["sofa"].at(0.5).ap == 0.0
    assert not c["table"].evaluated and c["table"].at(0.5).ap is None


def test_class_absent_from_ground_truth_is_excluded():
    gts = [(0, 0, cube(0))]
    c = run([(0, 0, 1.0, cube(0)), (0, 1, 0.9, cube(0))], gts)
    assert c["chair"].at(0.5).ap == 1.0
    assert not c["table"].evaluated and c["table"].n_pred == 1 and c["table"].at(0.5).n_fp == 1


def test_other_classes_and_viewpoints_never_match():
    gts = [(0, 0, cube(0))]
    c = run([(1, 0, 1.0, cube(0)), (0, 1, 1.0, cube(0))], gts)
    assert c["chair"].at(0.25).ap == 0.0


def test_iou_exactly_at_the_threshold_is_not_a_true_positive():
    gts = [(0, 0, cube(0)), (0, 1, cube(0))]
    preds = [(0, 0, 1.0, cube(0.5, dx=2.0)), (0, 1, 1.0, cube(1.5, dx=4.0))]  # IoU exactly 0.5 and 0.25
    c = run(preds, gts, thresholds=(0.25, 0.5, 0.2499))
    assert [m.n_tp for m in c["chair"].by_threshold] == [1, 0, 1]
    assert [m.n_tp for m in c["table"].by_threshold] == [0, 0, 1]


def test_same_group_pairs():
    p, g = same_group_pairs(np.array([2, 0, 5, 2]), np.array([2, 2, 0, 7, 2]))
    assert list(zip(p.tolist(), g.tolist())) == [(0, 0), (0, 1), (0, 4), (1, 2), (3, 0), (3, 1), (3, 4)]


def test_average_precision_matches_the_mmdet3d_formula():
    rng = np.random.default_rng(0)
    for _ in range(50):
        tp = rng.random(rng.integers(1, 40)) < 0.5
        n_gt = int(tp.sum()) + int(rng.integers(0, 5)) or 1
        ctp = np.cumsum(tp)
        ref = average_precision_reference((ctp / n_gt).tolist(), (ctp / np.arange(1, len(tp) + 1)).tolist())
        assert average_precision(tp, n_gt) == pytest.approx(ref, abs=1e-12)


# ---------------------------------------------------------------------------------------------- scenes


def scene(rng, n_groups=8, gt_per_group=6, n_classes=3):
    gts, preds = [], []
    for g in range(n_groups):
        for _ in range(gt_per_group):
            b = [*rng.uniform(-3, 3, 2), rng.uniform(-0.5, 0.5), *rng.uniform(0.3, 1.5, 3), rng.uniform(-3, 3)]
            label = int(rng.integers(n_classes))
            gts.append((g, label, b))
            for _ in range(int(rng.integers(0, 3))):  # 0, 1 or 2 (duplicate) detections
                jitter = np.r_[rng.normal(0, 0.15, 3), np.exp(rng.normal(0, 0.15, 3)), rng.normal(0, 0.2)]
                pb = np.array(b) + np.r_[jitter[:3], 0, 0, 0, jitter[6]]
                pb[3:6] = np.array(b[3:6]) * jitter[3:6]
                preds.append((g, label, float(np.round(rng.random(), 2)), pb.tolist()))  # rounded: many ties
        for _ in range(3):  # false positives
            b = [*rng.uniform(-3, 3, 2), 0.0, *rng.uniform(0.3, 1.5, 3), rng.uniform(-3, 3)]
            preds.append((g, int(rng.integers(n_classes)), float(rng.random()), b))
    return preds, gts


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_scenes_agree_with_the_loop_reference(seed):
    rng = np.random.default_rng(seed)
    preds, gts = scene(rng)
    thresholds = (0.1, 0.25, 0.5, 0.7)
    got = run(preds, gts, thresholds=thresholds)
    for label, name in enumerate(CLASSES):
        ref = evaluate_class_reference(
            [(g, s, b) for g, lab, s, b in preds if lab == label], [(g, b) for g, lab, b in gts if lab == label],
            thresholds,
        )  # fmt: skip
        for m, (ap, ar) in zip(got[name].by_threshold, ref):
            assert m.ap == pytest.approx(ap, abs=1e-9) and m.ar == pytest.approx(ar, abs=1e-9)
    assert 0.1 < got["chair"].at(0.5).ap < 0.95  # a non-trivial scene


def test_invariant_under_prediction_order_with_distinct_scores():
    rng = np.random.default_rng(3)
    preds, gts = scene(rng)
    preds = [(g, lab, s + 1e-6 * i, b) for i, (g, lab, s, b) in enumerate(preds)]  # distinct
    ref = {k: v.serialize() for k, v in run(preds, gts).items()}
    perm = rng.permutation(len(preds))
    assert {k: v.serialize() for k, v in run([preds[i] for i in perm], gts).items()} == ref


def test_invariant_under_renaming_and_splitting_viewpoints():
    rng = np.random.default_rng(4)
    preds, gts = scene(rng)
    ref = {k: v.serialize() for k, v in run(preds, gts).items()}
    rename = {g: 100 - 7 * g for g in range(8)}
    renamed = run([(rename[g], lab, s, b) for g, lab, s, b in preds], [(rename[g], lab, b) for g, lab, b in gts])
    assert {k: v.serialize() for k, v in renamed.items()} == ref

    # merge viewpoints into one after moving each one far away: no cross pair overlaps, same result
    def moved(g, b):
        b = list(b)
        b[0] += 100.0 * g
        return b

    merged = run([(0, lab, s, moved(g, b)) for g, lab, s, b in preds], [(0, lab, moved(g, b)) for g, lab, b in gts])
    for k, v in merged.items():
        for a, r in zip(v.by_threshold, ref[k]["by_threshold"]):
            assert a.ap == pytest.approx(r["ap"], abs=1e-12) and a.ar == r["ar"]


def test_reference_gives_nan_without_ground_truth():
    ap, ar = evaluate_class_reference([(0, 1.0, cube(0))], [], (0.5,))[0]
    assert math.isnan(ap) and math.isnan(ar)


def errors(preds, gts, distance=0.5):
    pb = np.array([p[3] for p in preds], float).reshape(-1, 7)
    gb = np.array([g[2] for g in gts], float).reshape(-1, 7)
    return tp_errors(
        pb, np.array([p[2] for p in preds], float), np.array([p[1] for p in preds], int),
        np.array([p[0] for p in preds], int), gb, np.array([g[1] for g in gts], int),
        np.array([g[0] for g in gts], int), CLASSES, distance,
    )  # fmt: skip


def test_true_positive_errors_hand_computed():
    """Two chairs; a prediction 0.3 m off, 1.5 times as long and turned by 0.4 rad; a duplicate of lower score; one
    that is 0.6 m off (beyond 0.5 m); a table prediction on a chair (other class). Hand values: ATE 0.3; ASE
    1 - 1 / 1.5 (the aligned boxes: intersection 1, union 1.5); AOE 0.4."""
    gts = [(0, 0, cube(0.0)), (0, 0, cube(5.0)), (1, 1, cube(0.0))]
    near = [0.0, 0.3, 0.0, 1.5, 1.0, 1.0, 0.4]
    preds = [
        (0, 0, 0.9, near),
        (0, 0, 0.8, cube(0.1)),  # nearer, but the box is claimed by the higher score: a false positive
        (0, 0, 0.7, cube(5.6)),
        (0, 1, 0.6, cube(5.0)),  # viewpoint 0 has no table
    ]
    e = errors(preds, gts)
    assert set(e) == {"chair", "table"}  # classes with ground truth
    assert e["chair"]["n_tp"] == 1
    assert e["chair"]["ATE"] == pytest.approx(0.3, abs=1e-12)
    assert e["chair"]["ASE"] == pytest.approx(1 - 1 / 1.5, abs=1e-12)
    assert e["chair"]["AOE"] == pytest.approx(0.4, abs=1e-12)
    assert e["table"] == {"n_tp": 0, "ATE": None, "ASE": None, "AOE": None}
    assert errors(preds, gts, distance=0.7)["chair"]["n_tp"] == 2  # the 0.6 m one counts at 0.7 m


def test_orientation_error_is_modulo_a_half_turn():
    gts = [(0, 0, cube(0.0))]
    for yaw, expected in [(math.pi, 0.0), (math.pi - 0.2, 0.2), (math.pi / 2, math.pi / 2), (-0.3, 0.3)]:
        box = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, yaw]
        assert errors([(0, 0, 1.0, box)], gts)["chair"]["AOE"] == pytest.approx(expected, abs=1e-12)
    # the same box written twice (dx, dy swapped and a quarter turn): no scale or orientation error
    long = [(0, 0, [0.0, 0.0, 0.0, 1.0, 2.0, 1.0, 0.0])]
    e = errors([(0, 0, 1.0, [0.0, 0.0, 0.0, 2.0, 1.0, 1.0, math.pi / 2])], long)["chair"]
    assert e["ASE"] == pytest.approx(0.0, abs=1e-12) and e["AOE"] == pytest.approx(0.0, abs=1e-12)
