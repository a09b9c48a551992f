"""``bsg det-table``: content-addressed runs, end to end on the tiny build, no recompute, resumed steps."""

import json
import shutil

import numpy as np
import pytest
import torch
from build_fixtures import build

from bsg.cli import main as bsg_main
from bsg.det.config import apply_overrides, load_config
from bsg.det.data import open_reader
from bsg.det.engine import train
from bsg.experiments.det_table import (
    METRICS,
    TABLES,
    aabb_ground_truth,
    markdown,
    run_key,
    run_table,
    shards_digest,
    variant_configs,
)
from bsg.experiments.det_table_cli import parse_seeds_for
from m3d2.errors import InputError
from m3d2.eval.ground_truth import GroundTruth

TINY = ["train.max_steps=2", "train.eval_every=1000", "train.ckpt_every=1000", "train.log_every=1"]


def test_run_key_is_stable_and_differs_between_variants_seeds_and_builds():
    base = load_config("det_tiny", TINY)
    z2, z4 = (variant_configs(base, v, 2) for v in TABLES["z"][:2])
    assert run_key(z2[0], "d") == run_key(variant_configs(base, TABLES["z"][0], 1)[0], "d")  # stable
    keys = {run_key(c, "d") for c in [*z2, *z4]}
    assert len(keys) == 4  # variants and seeds differ
    assert run_key(z2[0], "d") != run_key(z2[0], "e")  # another build
    assert [c.train.seed for c in z2] == [0, 1] and z2[0].model.num_z == 2 and z4[0].model.num_z == 4
    # Z=4 is det_tiny's default: the same run as the base config, so every table shares it
    assert run_key(z4[0], "d") == run_key(variant_configs(base, TABLES["targets"][0], 1)[0], "d")


def test_the_decoder_table_finds_the_runs_recorded_before_its_field_existed():
    """Its global row is the run the other tables recorded with the global decoder (same key), its deformable row
    is today's default (det_tiny's base), and the three rows are three runs."""
    base = load_config("det_tiny", TINY)
    former = apply_overrides(base, ["model.decoder_attention=global"])
    rows = [variant_configs(base, v, 1)[0] for v in TABLES["decoder"]]
    assert run_key(rows[0], "d") == run_key(former, "d")
    assert run_key(rows[1], "d") == run_key(base, "d")
    assert len({run_key(c, "d") for c in rows}) == 3 and rows[2].model.decoder_image_attention


def test_unknown_table_or_variant_is_an_input_error(tmp_path):
    base = load_config("det_tiny", TINY)
    with pytest.raises(InputError, match="unknown"):
        run_table("nope", base, "x", tmp_path)
    with pytest.raises(InputError, match="Z=3"):
        run_table("z", base, "x", tmp_path, only=("Z=3",))


def _mtimes(out):
    return {p: p.stat().st_mtime_ns for p in sorted(out.glob("runs/*/run.json"))}


def test_z_table_end_to_end_rerun_and_interrupted_variant(built, tmp_path):
    torch.set_num_threads(1)
    out = tmp_path / "table"
    args = ["det-table", "--table", "z", "--shards", str(built), "--config", "det_tiny", "--out", str(out),
            "--variants", "Z=2", "Z=4"]  # fmt: skip
    for s in TINY:
        args += ["--set", s]
    assert bsg_main(args) == 0
    result = json.loads((out / "z.json").read_text())
    assert {"table", "split", "metrics", "base_config", "shards", "variants"} <= set(result)
    assert [v["name"] for v in result["variants"]] == ["Z=2", "Z=4"]
    for v in result["variants"]:
        assert {"overrides", "seeds", "runs", "mean", "std", "per_seed", "paper"} <= set(v)
        assert set(v["mean"]) == set(v["std"]) == set(METRICS) and v["seeds"] == [0]
        assert all(0.0 <= v["per_seed"][0][k] <= 1.0 for k in METRICS)
        run = out / v["runs"][0]
        assert (run / "eval" / "val_unseen" / "metrics_summary.json").exists()
        assert (run / "bev_store" / "meta.json").exists()
        summary = json.loads((run / "eval" / "val_unseen" / "metrics_summary.json").read_text())
        assert v["per_class"] == {c: {"AP@0.25": e["AP@0.25"], "AP@0.50": e["AP@0.50"], "n_gt": e["n_gt"]}
                                  for c, e in summary["per_class"].items()}  # fmt: skip
        vals = [json.loads(line) for line in open(run / "log.jsonl") if "val/mAP@0.25" in line]
        assert vals and v["per_seed"][0]["curve"] == [[r["step"], r["val/mAP@0.25"], r["val/mAP@0.50"]] for r in vals]
        assert v["per_seed"][0]["tp_errors"] == {k: summary["tp_errors"][k] for k in ("mATE", "mASE", "mAOE")}
        assert v["tp_errors"] == v["per_seed"][0]["tp_errors"]  # one seed: the mean is that seed's
    assert result["variants"][0]["paper"]["mAP@0.50"] == 0.260 and result["variants"][1]["paper"]["mAR@0.50"] == 0.488
    assert "| Z=2 |" in (out / "z.md").read_text()
    first = next(iter(result["variants"][0]["per_class"]))
    assert f"| {first} | {result['variants'][0]['per_class'][first]['n_gt']} | " in (out / "z.md").read_text()
    assert (out / "z.png").read_bytes()[:4] == b"\x89PNG"
    assert "| variant | mATE (m) | mASE | mAOE (deg) |" in (out / "z.md").read_text()

    before = _mtimes(out)
    base = load_config("det_tiny", TINY)
    again, steps = run_table("z", base, str(built), out, only=("Z=2", "Z=4"), echo=lambda s: None)
    assert (steps.trained, steps.predicted, steps.evaluated, steps.extracted) == (0, 0, 0, 0)
    assert _mtimes(out) == before and again["variants"] == result["variants"]

    # an evaluation written before m3d2 eval had the true-positive errors is redone from the stored predictions
    z4_summary = out / result["variants"][1]["runs"][0] / "eval" / "val_unseen" / "metrics_summary.json"
    old = json.loads(z4_summary.read_text())
    z4_summary.write_text(json.dumps({k: v for k, v in old.items() if k != "tp_errors"}))
    again, steps = run_table("z", base, str(built), out, only=("Z=2", "Z=4"), echo=lambda s: None)
    assert (steps.trained, steps.predicted, steps.evaluated, steps.extracted) == (0, 0, 1, 0)
    assert again["variants"] == result["variants"] and json.loads(z4_summary.read_text()) == old
    before = _mtimes(out)

    z2 = out / result["variants"][0]["runs"][0]
    shutil.rmtree(z2 / "eval")  # interrupted after predicting
    shutil.rmtree(z2 / "bev_store")
    again, steps = run_table("z", base, str(built), out, only=("Z=2", "Z=4"), echo=lambda s: None)
    assert (steps.trained, steps.predicted, steps.evaluated, steps.extracted) == (0, 0, 1, 1)
    assert again["variants"] == result["variants"] and _mtimes(out) == before
    assert again["shards"]["manifest_sha256"] == shards_digest(built)

    # the same runs scored with test-time augmentation: no training, their own predictions, evaluations and table
    plain_md = (out / "z.md").read_text()
    assert bsg_main([*args, "--tta-turns", "2", "--tta-mirror"]) == 0
    tta = json.loads((out / "z-tta2m.json").read_text())
    assert tta["tag"] == "tta2m" and tta["tta"]["turns"] == 2 and tta["tta"]["mirror"] and _mtimes(out) == before
    for v in tta["variants"]:
        run = out / v["runs"][0]
        assert (run / "predictions" / "val_unseen-tta2m.parquet").exists()
        summary = json.loads((run / "eval" / "val_unseen-tta2m" / "metrics_summary.json").read_text())
        assert v["per_seed"][0]["mAP@0.25"] == summary["mAP@0.25"]
    assert "Test-time augmentation: 4 test-time passes (2 turns, each mirrored)" in (out / "z-tta2m.md").read_text()
    assert (out / "z.md").read_text() == plain_md

    # a second seed for one variant only: one new training, the other variant's row unchanged
    again, steps = run_table("z", base, str(built), out, only=("Z=2", "Z=4"), seeds_for={"Z=2": 2}, echo=lambda s: None)
    assert steps.trained == 1 and [v["seeds"] for v in again["variants"]] == [[0, 1], [0]]
    assert again["variants"][1] == result["variants"][1]
    assert again["variants"][0]["per_seed"][0] == result["variants"][0]["per_seed"][0]
    assert not again["shards"]["path"].startswith("/") and (out / again["shards"]["path"]).resolve() == built.resolve()


def test_seeds_for_names_variants_of_the_table_and_positive_counts(tmp_path):
    base = load_config("det_tiny", TINY)
    with pytest.raises(InputError, match="--seeds-for Z=3: not in table z"):
        run_table("z", base, "x", tmp_path, seeds_for={"Z=3": 2})
    with pytest.raises(InputError, match="--seeds-for Z=2=0: expected >= 1"):
        run_table("z", base, "x", tmp_path, seeds_for={"Z=2": 0})
    assert parse_seeds_for(["BEVFormer=2", "Z=2=3"]) == {"BEVFormer": 2, "Z=2": 3}
    for bad in ("BEVFormer", "=2", "LSS=two"):
        with pytest.raises(InputError, match="expected NAME=N"):
            parse_seeds_for([bad])
    assert not (tmp_path / "runs").exists()


def test_view_transformers_without_depth_shards_fails_before_training(tmp_path):
    with pytest.raises(InputError, match="--depth-shards"):
        run_table("view-transformers", load_config("det_tiny", TINY), "x", tmp_path)
    assert not (tmp_path / "runs").exists()


def test_interrupted_training_is_resumed(built, tmp_path):
    torch.set_num_threads(1)
    base = load_config("det_tiny", TINY)
    (cfg,) = variant_configs(base, TABLES["targets"][1], 1)  # AABB
    run = tmp_path / "runs" / run_key(cfg, shards_digest(built))
    train(cfg, open_reader(built), run, stop_after=1, progress=False, echo=lambda s: None)
    assert not json.loads((run / "run.json").read_text())["finished"]
    result, steps = run_table("targets", base, str(built), tmp_path, only=("AABB",), echo=lambda s: None)
    assert steps.trained == 1 and result["variants"][0]["runs"] == [run.relative_to(tmp_path).as_posix()]
    assert json.loads((run / "run.json").read_text())["finished"]
    assert (run / "eval_aabb" / "val_unseen" / "metrics_details.json").exists() and steps.evaluated == 2
    assert set(result["variants"][0]["mean_on_aabb_annotations"]) == set(METRICS)
    records = [json.loads(line) for line in open(run / "log.jsonl")]
    assert [r["step"] for r in records if "loss" in r] == [1, 2]  # step 1 kept, step 2 trained on resume
    shutil.rmtree(run / "eval_aabb")
    _, steps = run_table("targets", base, str(built), tmp_path, only=("AABB",), echo=lambda s: None)
    assert (steps.trained, steps.predicted, steps.evaluated, steps.extracted) == (0, 0, 1, 0)


def test_markdown_has_mean_std_and_the_paper_rows():
    rows = [{"name": n, "overrides": [f"model.num_z={z}"], "seeds": [0, 1], "runs": ["runs/a", "runs/b"],
             "mean": dict.fromkeys(METRICS, 0.3), "std": dict.fromkeys(METRICS, np.std([0.2, 0.4], ddof=1)),
             "paper": p} for n, z, p in [("Z=2", 2, TABLES["z"][0].paper), ("Z=3", 3, {})]]  # fmt: skip
    md = markdown({"table": "z", "split": "val_unseen", "paper_note": "n", "variants": rows})
    assert "| Z=2 | `model.num_z=2` | 2 | 30.00 ± 14.14 |" in md and "| 26.0 | 44.3 | runs/a, runs/b |" in md
    assert "| — | — |" in md  # no paper row
    assert "mAOE" not in md  # rows without true-positive errors: no such table
    rows[0]["tp_errors"] = {"mATE": 0.25, "mASE": 0.5, "mAOE": np.pi / 4}
    rows[1]["tp_errors"] = {"mATE": None, "mASE": None, "mAOE": None}  # no true positive
    md = markdown({"table": "z", "split": "val_unseen", "paper_note": "n", "variants": rows})
    assert "| Z=2 | 0.250 | 0.500 | 45.000 |" in md and "| Z=3 | — | — | — |" in md
    rows[1].update(seeds=[0], runs=["runs/c"], std=dict.fromkeys(METRICS, 0.0))  # one seed: its value, no "± 0.00"
    md = markdown({"table": "z", "split": "val_unseen", "paper_note": "n", "variants": rows})
    assert "| Z=3 | `model.num_z=3` | 1 | 30.00 | 30.00 |" in md and "± 0.00" not in md


def test_aabb_ground_truth_encloses_the_oriented_boxes():
    one = np.array(["a"])
    boxes = np.array([[1.0, 2.0, 0.5, 2.0, 1.0, 0.8, np.pi / 4], [0.0, 0.0, 0.0, 2.0, 1.0, 1.0, np.pi / 2]])
    gt = GroundTruth("val_unseen", one, one, np.zeros(2, np.int64), np.array(["bed", "bed"]), boxes)
    out = aabb_ground_truth(gt).boxes
    side = 3 / np.sqrt(2)  # (2 + 1) cos 45 deg on both axes
    np.testing.assert_allclose(out[0], [1.0, 2.0, 0.5, side, side, 0.8, 0.0], atol=1e-12)
    # rotated by 90 degrees: x extent 1, y extent 2; canonical form keeps dx >= dy with yaw -pi/2 (the same box)
    np.testing.assert_allclose(out[1], [0.0, 0.0, 0.0, 2.0, 1.0, 1.0, -np.pi / 2], atol=1e-12)
    assert gt.boxes[0, 6] == np.pi / 4  # the input is untouched


def test_view_transformers_table_trains_bevdepth_on_the_depth_build(tiny_world, built, tmp_path):
    torch.set_num_threads(1)
    depth = tmp_path / "depth_build"
    build(tiny_world, depth, with_depth=True)
    result, steps = run_table("view-transformers", load_config("det_tiny", TINY), str(built), tmp_path / "t",
                              depth_shards=str(depth), echo=lambda s: None)  # fmt: skip
    names = ["LSS", "BEVDepth", "BEVFormer", "BEVFormer + depth aux"]
    assert [v["name"] for v in result["variants"]] == names and steps.trained == 4
    assert [v["shards"] for v in result["variants"]] == ["shards", "depth", "shards", "depth"]
    assert [v["paper"].get("mAP@0.50") for v in result["variants"]] == [0.188, 0.252, 0.299, None]
    assert result["depth_shards"]["manifest_sha256"] == shards_digest(depth) != shards_digest(built)


def test_exported_records_rebuild_the_table_in_a_fresh_folder_without_training(built, tmp_path, capsys):
    """``--export`` packs each run's record (no checkpoints, predictions or BEV store) beside the table; restored into
    a fresh folder with ``--restore`` the table comes back equal with nothing trained or scored, and another split,
    which needs the checkpoint, is one error naming the run."""
    from bsg.experiments.records import RECORDS, read_archive

    torch.set_num_threads(1)
    out, docs, fresh = tmp_path / "table", tmp_path / "docs", tmp_path / "fresh"
    args = ["det-table", "--table", "z", "--shards", str(built), "--config", "det_tiny", "--variants", "Z=2"]
    for s in TINY:
        args += ["--set", s]
    assert bsg_main([*args, "--out", str(out), "--export", str(docs)]) == 0
    assert "exported the table and 1 run records" in capsys.readouterr().out
    result = json.loads((docs / "z.json").read_text())
    (run,) = result["variants"][0]["runs"]
    members = read_archive(docs / RECORDS)
    assert {f"{run}/config.yaml", f"{run}/run.json", f"{run}/log.jsonl"} <= set(members)
    assert f"{run}/eval/val_unseen/metrics_summary.json" in members
    assert not [m for m in members if m.endswith(".pt") or "/predictions/" in m or "/bev_store/" in m]

    assert bsg_main([*args, "--out", str(fresh), "--restore", str(docs / RECORDS)]) == 0
    lines = capsys.readouterr().out
    assert f"--restore: wrote {len(members)} record files" in lines
    assert "ran: 0 trainings, 0 predictions, 0 evaluations, 0 BEV stores" in lines
    assert json.loads((fresh / "z.json").read_text())["variants"] == result["variants"]
    assert bsg_main([*args, "--out", str(fresh), "--split", "test"]) == 2
    err = capsys.readouterr().err
    assert f"{run.split('/')[-1]}: finished but has no best.pt or last.pt" in err and "test cannot be scored" in err
