"""``m3d2.eval.diagnose`` and ``m3d2 eval --diagnose / --fix``: oracle fixes of one box part at a time."""

import json

import numpy as np
import pytest
from eval_fixtures import write_build

from m3d2.cli import main
from m3d2.errors import InputError
from m3d2.eval.config import load_config
from m3d2.eval.diagnose import diagnose, fix_parts, pair_nearest
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.eval.predictions import Predictions, predictions_table, write_predictions
from m3d2.geometry import canonical_boxes

CHAIR = [1.0, 0.0, -0.5, 0.5, 0.4, 0.9, 0.3]
TABLE = [-2.0, 1.0, -0.8, 1.4, 0.8, 0.7, -0.2]


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    vps = [("val_unseen", "scanA", "vp0"), ("val_unseen", "scanA", "vp1")]
    boxes = [("val_unseen", "scanA", "vp0", "chair", CHAIR), ("val_unseen", "scanA", "vp0", "table", TABLE),
             ("val_unseen", "scanA", "vp1", "chair", CHAIR)]  # fmt: skip
    return write_build(tmp_path_factory.mktemp("diagnose") / "build", vps, boxes)


@pytest.fixture(scope="module")
def gt(build):
    return load_ground_truth(build, "val_unseen")


def preds(rows):
    """Predictions from ``(viewpoint, class, score, box7)`` rows of scan A."""
    boxes = canonical_boxes(np.array([r[3] for r in rows], np.float64))
    return Predictions(
        np.array(["scanA"] * len(rows)), np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows], np.float64), boxes,
    )  # fmt: skip


def shifted(box, dx=0.0, dy=0.0, dyaw=0.0, dsize=1.0):
    b = np.array(box, np.float64)
    b[:2] += dx, dy
    b[3:6] *= dsize
    b[6] += dyaw
    return b


def test_a_prediction_pairs_with_the_nearest_ground_truth_of_its_class_and_viewpoint_only(gt):
    p = preds([
        ("vp0", "chair", 0.9, shifted(CHAIR, dx=0.3)),  # the vp0 chair
        ("vp0", "chair", 0.8, shifted(TABLE, dx=0.1)),  # at the table, but a chair: no chair within 0.5 m
        ("vp1", "table", 0.7, CHAIR),  # at vp1's chair, but vp1 has no table
        ("vp1", "chair", 0.6, shifted(CHAIR, dx=0.6)),  # vp1's chair, beyond 0.5 m
    ])  # fmt: skip
    chair0, chair1 = 0, 2  # box order of the fixture's build, per viewpoint
    vp_of = gt.viewpoints[gt.box_viewpoint]
    assert list(vp_of[[chair0, chair1]]) == ["vp0", "vp1"] and list(gt.class_name[[chair0, chair1]]) == ["chair"] * 2
    assert pair_nearest(gt, p).tolist() == [chair0, -1, -1, -1]
    assert pair_nearest(gt, p, radius=0.7).tolist() == [chair0, -1, -1, chair1]
    with pytest.raises(InputError, match="radius"):
        pair_nearest(gt, p, radius=0)


def test_fixing_a_part_replaces_only_its_columns_of_the_paired_rows(gt):
    wrong = shifted(CHAIR, dx=0.2, dyaw=0.5, dsize=1.3)
    wrong[2] -= 0.2
    far = shifted(TABLE, dx=3.0)
    p = preds([("vp0", "chair", 0.9, wrong), ("vp0", "table", 0.5, far)])
    pairs = pair_nearest(gt, p)
    assert pairs[1] == -1
    chair = canonical_boxes(np.array([CHAIR]))[0]
    expect = {"centre": (0, 1), "height": (2,), "extents": (3, 4, 5), "yaw": (6,)}
    for part, cols in expect.items():
        fixed = fix_parts(p, gt, pairs, [part])
        keep = [c for c in range(7) if c not in cols]
        np.testing.assert_allclose(fixed.boxes[0, cols], chair[list(cols)])
        np.testing.assert_allclose(fixed.boxes[0, keep], p.boxes[0, keep])
        np.testing.assert_array_equal(fixed.boxes[1], p.boxes[1])  # unpaired: untouched
        assert fixed.record["oracle"]["parts"] == [part]
    np.testing.assert_allclose(fix_parts(p, gt, pairs, list(expect)).boxes[0], chair)
    np.testing.assert_array_equal(p.boxes[0], canonical_boxes(wrong[None])[0])  # the input is not changed
    with pytest.raises(InputError, match="oracle part 'size'"):
        fix_parts(p, gt, pairs, ["size"])


def test_diagnose_names_the_part_that_costs_the_ap(gt):
    """Every prediction off only by its centre (0.3-0.35 m on boxes 0.4-0.8 m wide): no IoU reaches 0.5, fixing the
    yaw or the extents does not bring it back, fixing the centre does, and all four give the ground truth."""
    p = preds([
        ("vp0", "chair", 0.9, shifted(CHAIR, dx=0.3)), ("vp0", "table", 0.8, shifted(TABLE, dy=0.35)),
        ("vp1", "chair", 0.7, shifted(CHAIR, dx=-0.3)),
    ])  # fmt: skip
    rows = {" + ".join(r["fixed"]): r for r in diagnose(gt, p, load_config())}
    assert list(rows) == ["", "centre", "height", "extents", "yaw", "centre + height + extents + yaw"]
    assert rows[""]["summary"]["mAP@0.50"] == 0 and rows[""]["summary"]["mAP@0.25"] > 0
    for part in ("height", "extents", "yaw"):
        assert rows[part]["summary"]["mAP@0.50"] == rows[""]["summary"]["mAP@0.50"]
    assert rows["centre"]["summary"]["mAP@0.50"] == 1.0
    assert rows["centre + height + extents + yaw"]["summary"] == {"mAP@0.25": 1, "mAR@0.25": 1, "mAP@0.50": 1,
                                                                  "mAR@0.50": 1}  # fmt: skip
    assert rows[""]["paired"] == 3 and rows[""]["paired_gt"] == 3 and rows[""]["radius"] == 0.5


def test_cli_diagnose_writes_the_decomposition_and_fix_scores_the_fixed_boxes(build, tmp_path, capsys):
    p = preds([("vp0", "chair", 0.9, shifted(CHAIR, dx=0.3)), ("vp1", "chair", 0.7, shifted(CHAIR, dyaw=0.8))])
    path = tmp_path / "p.parquet"
    write_predictions(predictions_table(p.scan, p.viewpoint, p.class_name, p.score, p.boxes), path)
    args = ["eval", "--gt", str(build), "--split", "val_unseen", "--pred", str(path), "--no-plots"]
    assert main([*args, "--diagnose", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "2 of 2 predictions within 0.5 m" in out and "2 of 3 ground-truth boxes paired" in out
    saved = json.loads((tmp_path / "d" / "diagnosis.json").read_text())
    assert saved["split"] == "val_unseen" and [r["fixed"] for r in saved["rows"]][:2] == [[], ["centre"]]
    assert main([*args, "--fix", "centre", "yaw", "--out", str(tmp_path / "f")]) == 0
    fixed = json.loads((tmp_path / "f" / "metrics_summary.json").read_text())
    assert fixed["per_class"]["chair"]["AP@0.50"] == 1.0 and fixed["per_class"]["table"]["AR@0.50"] == 0.0
    assert "taken from the nearest ground truth within 0.5 m" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # one or the other
        main([*args, "--fix", "centre", "--diagnose"])
    assert main([*args, "--diagnose", "--fix-radius", "-1"]) == 2
    assert "oracle radius: expected a number > 0" in capsys.readouterr().err
