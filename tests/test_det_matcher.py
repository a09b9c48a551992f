"""Hungarian matcher (batched == single, empty targets, hand cases), focal loss and the loss dicts."""

import math

import numpy as np
import pytest
import torch

from bsg.det.boxes import encode_boxes
from bsg.det.config import DetConfig
from bsg.det.losses import build_criterion, sigmoid_focal_loss, weighted_total
from bsg.det.matcher import HungarianMatcher
from bsg.det.postprocess import postprocess


def random_problem(B=4, Q=9, C=17, sizes=(3, 0, 5, 1), seed=0):
    g = torch.Generator().manual_seed(seed)
    logits = torch.randn(B, Q, C, generator=g)
    codes = torch.randn(B, Q, 8, generator=g)
    targets = [
        {"labels": torch.randint(0, C, (n,), generator=g), "codes": torch.randn(n, 8, generator=g)} for n in sizes
    ]
    return logits, codes, targets


def test_batched_equals_single():
    logits, codes, targets = random_problem()
    m = HungarianMatcher()
    batched = m(logits, codes, targets)
    for b in range(len(targets)):
        ((src, tgt),) = m(logits[b : b + 1], codes[b : b + 1], targets[b : b + 1])
        assert torch.equal(batched[b][0], src) and torch.equal(batched[b][1], tgt)
        assert len(src) == min(logits.shape[1], len(targets[b]["labels"]))


def test_empty_targets():
    logits, codes, _ = random_problem(B=2)
    empty = [{"labels": torch.zeros(0, dtype=torch.int64), "codes": torch.zeros(0, 8)} for _ in range(2)]
    for src, tgt in HungarianMatcher()(logits, codes, empty):
        assert src.numel() == 0 and tgt.numel() == 0
    crit, w = build_criterion(DetConfig())
    out = {"logits": logits[None], "codes": codes[None]}
    terms = crit(out, empty)
    assert terms["loss_bbox"] == 0 and terms["loss_cls"] > 0  # every query is pushed to background


def test_matcher_hand_case_follows_boxes_and_classes():
    # two targets, three queries; query 2 is the exact box of target 0, query 0 of target 1
    t_codes = torch.tensor([[1.0] * 8, [-1.0] * 8])
    codes = torch.stack([t_codes[1], torch.zeros(8), t_codes[0]])[None]
    logits = torch.full((1, 3, 4), -5.0)
    targets = [{"labels": torch.tensor([2, 3]), "codes": t_codes}]
    ((src, tgt),) = HungarianMatcher(cls_cost=0.0)(logits, codes, targets)
    assert dict(zip(src.tolist(), tgt.tolist())) == {0: 1, 2: 0}
    # classes alone: query 1 is confident in class 3, query 0 in class 2, boxes uninformative
    logits = torch.full((1, 3, 4), -5.0)
    logits[0, 1, 3] = logits[0, 0, 2] = 5.0
    ((src, tgt),) = HungarianMatcher(bbox_cost=0.0)(logits, torch.zeros(1, 3, 8), targets)
    assert dict(zip(src.tolist(), tgt.tolist())) == {0: 0, 1: 1}


def test_focal_loss_hand_value():
    # one logit 0 (p = 0.5) with target 1: alpha * (1 - 0.5)^2 * log 2; with target 0: (1 - alpha) * 0.25 * log 2
    x = torch.zeros(1, 1)
    assert math.isclose(
        float(sigmoid_focal_loss(x, torch.ones(1, 1), 0.25, 2.0)), 0.25 * 0.25 * math.log(2), rel_tol=1e-6
    )
    assert math.isclose(
        float(sigmoid_focal_loss(x, torch.zeros(1, 1), 0.25, 2.0)), 0.75 * 0.25 * math.log(2), rel_tol=1e-6
    )


def test_criterion_terms_and_weights():
    cfg = DetConfig()
    crit, w = build_criterion(cfg)
    L, B, Q, C = 3, 4, 9, 17
    logits, codes, targets = random_problem(B, Q, C)
    out = {"logits": torch.randn(L, B, Q, C), "codes": torch.randn(L, B, Q, 8)}
    out["logits"][-1], out["codes"][-1] = logits, codes
    terms = crit(out, targets)
    assert set(terms) == {"loss_cls", "loss_bbox", "loss_cls_0", "loss_bbox_0", "loss_cls_1", "loss_bbox_1"}
    total = weighted_total(terms, w)
    expected = sum(2.0 * terms[k] if k.startswith("loss_cls") else 0.25 * terms[k] for k in terms)
    assert torch.isclose(total, expected)
    # the L1 term is the mean over matched boxes of the summed |code difference|
    indices = crit.matcher(logits, codes, targets)
    l1 = sum(float((codes[b, s] - targets[b]["codes"][t]).abs().sum()) for b, (s, t) in enumerate(indices))
    assert math.isclose(float(terms["loss_bbox"]), l1 / 9, rel_tol=1e-5)


def test_perfect_predictions_have_zero_box_loss_and_are_recovered_by_postprocess():
    boxes = torch.tensor([[1.0, 2.0, -0.5, 1.2, 0.6, 0.8, 0.3], [-2.0, 0.5, 0.0, 0.9, 0.9, 1.5, -1.0]])
    codes = torch.zeros(1, 5, 8)
    codes[0, [3, 1]] = encode_boxes(boxes, "sincos")
    logits = torch.full((1, 5, 17), -8.0)
    logits[0, 3, 4] = logits[0, 1, 7] = 8.0
    crit, _ = build_criterion(DetConfig())
    terms = crit(
        {"logits": logits[None], "codes": codes[None]},
        [{"labels": torch.tensor([4, 7]), "codes": encode_boxes(boxes, "sincos")}],
    )
    assert float(terms["loss_bbox"]) < 1e-6
    det = postprocess(logits, codes, topk=2, yaw_code="sincos")[0]
    assert sorted(det.labels.tolist()) == [4, 7]
    np.testing.assert_allclose(det.boxes[np.argsort(det.labels)], boxes.numpy(), atol=1e-6)


@pytest.mark.parametrize("k", [1, 20])
def test_postprocess_topk_is_sorted(k):
    logits, codes, _ = random_problem(B=2)
    dets = postprocess(logits, codes, topk=k, yaw_code="sincos")
    for d in dets:
        assert len(d.scores) == k and np.all(np.diff(d.scores) <= 0)
        assert np.all(d.boxes[:, 3] >= d.boxes[:, 4]) and np.all(
            (d.boxes[:, 6] >= -np.pi / 2) & (d.boxes[:, 6] < np.pi / 2)
        )
