"""``m3d2 eval`` end to end: oracle, jittered predictions, outputs, errors; and the jitter tool."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
from eval_fixtures import random_build

from m3d2.cli import main
from m3d2.errors import InputError
from m3d2.eval.evaluate import evaluate
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.eval.perturb import jitter_predictions
from m3d2.eval.predictions import load_predictions, predictions_from_table, write_predictions

ROOT = Path(__file__).resolve().parents[1]


def load_jitter_tool():
    spec = importlib.util.spec_from_file_location("jitter_predictions", ROOT / "tools" / "jitter_predictions.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    return random_build(tmp_path_factory.mktemp("eval") / "build", seed=0, n_viewpoints=9, boxes_per_viewpoint=6)


def summary(out):
    return json.loads((Path(out) / "metrics_summary.json").read_text())


def test_oracle_gives_exactly_one(build, tmp_path, capsys):
    assert main(["eval", "--gt", str(build), "--split", "val_unseen", "--oracle", "--out", str(tmp_path)]) == 0
    s = summary(tmp_path)
    for key in ("mAP@0.25", "mAR@0.25", "mAP@0.50", "mAR@0.50"):
        assert s[key] == 1.0
    assert all(v == 1.0 for c in s["per_class"].values() for k, v in c.items() if k[:2] in ("AP", "AR"))
    assert set(s["per_class"]) == {"chair", "table", "door", "sofa"}
    assert "sink" in s["excluded_classes"] and s["n_gt"] == 54
    for name in ("metrics_details.json", "pr_curves_iou0.25.png", "pr_curves_iou0.50.png"):
        assert (tmp_path / name).stat().st_size > 0
    details = json.loads((tmp_path / "metrics_details.json").read_text())
    assert details["eval_config"]["iou_thresholds"] == [0.25, 0.5]
    assert details["inputs"]["predictions"]["oracle"] is True
    assert "mean" in capsys.readouterr().out
    tp = s["tp_errors"]
    assert tp["distance"] == 0.5 and (tp["mATE"], tp["mASE"], tp["mAOE"]) == (0.0, 0.0, 0.0)
    assert sum(e["n_tp"] for e in tp["per_class"].values()) == 54
    assert details["tp_errors"]["per_class"] == tp["per_class"]


def test_true_positive_errors_grow_with_the_jitter(build, tmp_path):
    """Jitter of the yaw alone moves only the orientation error; of the centres, the translation error (and the
    number of true positives within the distance)."""
    gt = load_ground_truth(build, "val_unseen")
    out = {}
    for name, sigmas in {"yaw": (0.0, 0.0, 0.3), "centre": (0.15, 0.0, 0.0)}.items():
        table = jitter_predictions(gt, *sigmas, drop=0.0, false_positives=0.0, seed=1)
        out[name] = evaluate(build, "val_unseen", predictions_from_table(table, gt), tp_distance=0.5).summary()
    yaw, centre = out["yaw"]["tp_errors"], out["centre"]["tp_errors"]
    assert yaw["mATE"] < 1e-9 and yaw["mASE"] < 1e-9 and 0.1 < yaw["mAOE"] < 0.4
    assert 0.05 < centre["mATE"] < 0.5 and centre["mAOE"] < 1e-9
    assert sum(e["n_tp"] for e in yaw["per_class"].values()) == 54
    with pytest.raises(InputError, match="tp distance"):
        evaluate(build, "val_unseen", predictions_from_table(table, gt), tp_distance=0.0)
    without = evaluate(build, "val_unseen", predictions_from_table(table, gt), tp_distance=None)
    assert "tp_errors" not in without.summary() and "tp_errors" not in without.serialize()


def test_jittered_predictions_through_the_cli_are_deterministic(build, tmp_path, capsys):
    tool = load_jitter_tool()
    preds = tmp_path / "p.parquet"
    args = ["--gt", str(build), "--split", "val_unseen", "--out", str(preds), "--center-sigma", "0.1",
            "--size-sigma", "0.1", "--yaw-sigma", "0.1", "--drop", "0.1", "--false-positives", "0.2", "--seed", "0"]
    assert tool.main(args) == 0
    first = preds.read_bytes()
    assert tool.main(args) == 0
    assert preds.read_bytes() == first
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        assert main(["eval", "--gt", str(build), "--split", "val_unseen", "--pred", str(preds), "--out", str(out)]) == 0
    for name in ("metrics_summary.json", "metrics_details.json", "pr_curves_iou0.50.png"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes()
    s = summary(outs[0])
    assert 0.2 < s["mAP@0.50"] < s["mAP@0.25"] < 1.0 and s["mAR@0.50"] <= s["mAR@0.25"] < 1.0
    assert "AP@0.50" in capsys.readouterr().out


def test_iou_override(build, tmp_path):
    out = tmp_path / "o"
    argv = ["eval", "--gt", str(build), "--split", "val_unseen", "--oracle", "--iou", "0.7", "--out", str(out)]
    assert main([*argv, "--no-plots"]) == 0
    s = summary(out)
    assert s["mAP@0.70"] == 1.0 and "mAP@0.50" not in s and not list(out.glob("*.png"))
    assert main(["eval", "--gt", str(build), "--split", "val_unseen", "--oracle", "--iou", "1.5"]) == 2


def test_malformed_predictions_exit_2_with_one_line(build, tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    ok = {"scan": "scan0000000xx", "viewpoint": "vp000", "class_name": "chair", "score": 0.5,
          "cx": 0, "cy": 0, "cz": 0, "dx": 1, "dy": 1, "dz": 1, "yaw": 0}  # fmt: skip
    bad.write_text(json.dumps(ok) + "\n" + json.dumps(ok | {"dy": -1}) + "\n")
    capsys.readouterr()
    assert main(["eval", "--gt", str(build), "--split", "val_unseen", "--pred", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{bad}:2: row 1: field 'dy'" in err
    assert main(["eval", "--gt", str(build), "--split", "val_unseen", "--pred", str(bad), "--drop-invalid"]) == 0
    assert "non-positive size 1" in capsys.readouterr().out
    assert main(["eval", "--gt", str(build), "--split", "nope", "--oracle"]) == 2


def test_subprocess_oracle(build, tmp_path):
    out = tmp_path / "sub"
    cmd = [sys.executable, "-m", "m3d2", "eval", "--gt", str(build), "--split", "val_unseen", "--oracle",
           "--out", str(out), "--no-plots"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    assert summary(out)["mAP@0.50"] == 1.0


def test_jitter_sweep_is_monotone_and_drop_sets_the_recall(build):
    gt = load_ground_truth(build, "val_unseen")
    maps = []
    for sigma in (0.0, 0.05, 0.2):
        table = jitter_predictions(gt, sigma, sigma, sigma, drop=0.0, false_positives=0.0, seed=1)
        maps.append(evaluate(build, "val_unseen", predictions_from_table(table, gt)).summary()["mAP@0.50"])
    assert maps[0] == 1.0 and maps[0] > maps[1] > maps[2]
    # no jitter, only drops: every kept box is found, AR = kept / total per class
    table = jitter_predictions(gt, 0, 0, 0, drop=0.5, false_positives=1.0, seed=2)
    result = evaluate(build, "val_unseen", predictions_from_table(table, gt))
    kept = table.num_rows - len(gt.boxes)  # false positives = 1.0 x n_gt
    assert sum(c.at(0.5).n_tp for c in result.classes) == kept
    assert all(c.at(0.5).ap == c.at(0.5).ar for c in result.classes if c.evaluated)  # FPs all score lower


def test_jitter_is_deterministic_per_seed(build, tmp_path):
    gt = load_ground_truth(build, "val_unseen")
    a = jitter_predictions(gt, 0.1, 0.1, 0.1, 0.1, 0.2, seed=5)
    assert a.equals(jitter_predictions(gt, 0.1, 0.1, 0.1, 0.1, 0.2, seed=5))
    assert not a.equals(jitter_predictions(gt, 0.1, 0.1, 0.1, 0.1, 0.2, seed=6))
    scores = a["score"].to_numpy()
    assert ((scores > 0) & (scores <= 1)).all()
    p = tmp_path / "j.jsonl"
    write_predictions(a, p)
    assert len(load_predictions(p, gt)) == a.num_rows


def test_config_with_a_class_subset_reports_the_ignored_boxes(build, tmp_path):
    cfg = json.loads((ROOT / "m3d2" / "eval" / "configs" / "m3d2_indoor_v1.json").read_text())
    cfg["classes"] = ["chair", "table"]
    path = tmp_path / "subset.json"
    path.write_text(json.dumps(cfg))
    out = tmp_path / "o"
    argv = ["eval", "--gt", str(build), "--split", "val_unseen", "--oracle", "--config", str(path), "--out", str(out)]
    assert main([*argv, "--no-plots"]) == 0
    s = summary(out)
    assert set(s["per_class"]) == {"chair", "table"} and s["mAP@0.50"] == 1.0 and s["excluded_classes"] == []
    details = json.loads((out / "metrics_details.json").read_text())
    assert set(details["ignored"]["ground_truth"]) == {"door", "sofa"}


def test_pr_panel_says_why_it_is_empty():
    from m3d2.eval.data_classes import ClassMetrics, ThresholdMetrics
    from m3d2.eval.render import panel_note

    none = ThresholdMetrics(0.25, 0.0, 0.0, n_tp=0, n_fp=7)
    some = ThresholdMetrics(0.25, 0.5, 0.5, n_tp=1, n_fp=1, recall=(0.5,), precision=(0.5,), score=(0.9,))
    assert panel_note(ClassMetrics("sofa", 2, 7, (none,)), none) == "no true positive\n(7 predictions, 2 ground truth)"
    assert panel_note(ClassMetrics("sofa", 2, 2, (some,)), some) is None
    empty = ThresholdMetrics(0.25, None, None, n_tp=0, n_fp=3)
    assert panel_note(ClassMetrics("bed", 0, 3, (empty,)), empty) == "no ground truth"
