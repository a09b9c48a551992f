"""``bsg ablate``: every table end to end on the tiny world, shared rows as one run, no recompute, resumed runs."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from nav_fixtures import TINY_NAVIGATOR, FakeBev, FakePano
from pretrain_fixtures import FakeObjects

from bsg.cli import main as bsg_main
from bsg.det.config import load_config as load_det_config
from bsg.experiments import runs as ablate
from bsg.experiments.ablation import run_ablation
from bsg.experiments.det_table import TABLES as DET_VARIANTS
from bsg.experiments.identity import nav_key, store_digest, world_digest, world_identity
from bsg.experiments.plan import DET_METRICS, NAV_TABLES, TABLES, needed_stores, row_configs, table_rows
from bsg.experiments.records import RECORDS, read_archive, unpack
from bsg.experiments.report import export_records, markdown, write_table
from bsg.features import ViewpointObjects, write_bev_store, write_object_store, write_pano_store
from bsg.nav.world import NavWorld
from bsg.navigator.config import load_config, to_dict
from bsg.navigator.engine import train
from bsg.navigator.pretrain_config import load_config as load_pretrain_config
from bsg.navigator.stores import open_stores
from m3d2.errors import InputError

# one optimiser step of 2 episodes, validation on 2 episodes, 2 actions per episode: seconds per run
NAV = [*TINY_NAVIGATOR, "train.max_steps=1", "train.batch_size=2", "train.eval_every=1000", "train.ckpt_every=1000",
       "train.log_every=1", "train.max_minutes=0", "data.val_episodes=2", "policy.max_actions=2"]  # fmt: skip
DET = ["train.max_steps=2", "train.eval_every=1000", "train.ckpt_every=1000", "train.log_every=1"]
ROW_KEYS = {"name", "overrides", "bev", "init", "seeds", "runs", "configs", "checkpoints", "mean", "std", "per_seed",
            "paper"}  # fmt: skip
TABLE_KEYS = {"table", "source", "dataset", "split", "instruction_mode", "budget", "units", "metrics", "det_metrics",
              "base_config", "det_base_config", "pretrain_base_config", "world", "stores", "rows"}  # fmt: skip
PRE = ["train.max_steps=2", "train.batch_size=2", "train.eval_every=2", "train.ckpt_every=2", "train.log_every=1",
       "train.max_minutes=0", "data.val_episodes=2"]  # fmt: skip
QUIET = {"echo": lambda s: None}


@pytest.fixture(scope="module")
def stores(tiny_world, tmp_path_factory):
    """BEV, panoramic and object stores of the tiny world on disk (made-up features, deterministic)."""
    world = NavWorld(tiny_world)
    root = tmp_path_factory.mktemp("ablate_stores")
    bev, pano, objects = FakeBev(world), FakePano(world), FakeObjects(world)
    keys = sorted(bev.keys())
    write_bev_store(root / "bev", keys, [np.stack([bev.get(*k) for k in keys])], bev.cell_centres, "float32", {})
    angles = np.stack([pano.angles(*k) for k in keys])
    write_pano_store(root / "pano", keys, [np.stack([pano.get(*k) for k in keys])], angles, "float32", {})
    items = [ViewpointObjects(objects.get(*k), *objects.objects(*k)) for k in keys]
    write_object_store(root / "objects", keys, items, "float32", {})
    return {"bev": str(root / "bev"), "pano": str(root / "pano"), "objects": str(root / "objects")}


def _args(table, world, out, stores, *extra, dataset="r2r"):
    args = ["ablate", "--table", table, "--seeds", "1", "--dataset", dataset, "--data", str(world), "--bev",
            stores["bev"], "--pano", stores["pano"], "--out", str(out), *extra]  # fmt: skip
    for s in NAV:
        args += ["--set", s]
    return args


def _mtimes(out):
    """Every JSON of the runs (run.json, ablate.json, eval, the untrained store's meta.json), by modification time."""
    return {p: p.stat().st_mtime_ns for p in sorted([*out.glob("runs/**/*.json"), *out.glob("det/**/*.json")])}


def test_tables_hold_the_papers_rows():
    assert TABLES == ("components", "neighbourhood", "bev-update", "pretraining", "decision", "bev-models", "z",
                      "targets", "bev-stores")  # fmt: skip
    stores, _ = table_rows("bev-stores", {"b": "x", "a": "y"})  # the given stores' rows, in their order
    assert [(r.name, r.bev, r.overrides, r.paper) for r in stores] == [("b", "store", (), {}), ("a", "store", (), {})]
    scratch, pretrained = table_rows("pretraining")[0]
    assert (scratch.init, pretrained.init) == ("", "pretrain") and scratch.overrides == pretrained.overrides == ()
    rows, source = table_rows("components")
    assert "table:Component" in source
    assert [r.paper["reverie"]["sr"] for r in rows] == [0.4698, 0.3903, 0.4925, 0.5212]
    assert [r.paper["r2r"]["sr"] for r in rows] == [0.7152, 0.6556, 0.7265, 0.7373]
    assert [r.paper["r2r"]["spl"] for r in rows] == [0.6036, 0.5221, 0.6020, 0.6233]
    assert [r.paper["reverie"]["rgs"] for r in rows] == [0.3215, 0.2509, 0.3321, 0.3536]
    assert [r.bev for r in rows] == ["given", "given", "untrained", "given"]
    bev_update, _ = table_rows("bev-update")
    assert bev_update[0].paper["reverie"]["sr"] == 0.5030 and bev_update[1].paper == rows[3].paper
    decision, _ = table_rows("decision")
    paper_sr = [r.paper.get("reverie", {}).get("sr") for r in decision]
    assert paper_sr == [0.4698, 0.5018, 0.4825, 0.5127, None, 0.5212, None]
    z, _ = table_rows("z")
    assert [r.det for r in z] == list(DET_VARIANTS["z"])
    assert [r.paper["r2r"]["sr"] for r in z] == [0.7281, 0.7373, 0.7230]
    assert z[0].paper["det"] == {"mAP@0.50": 0.260, "mAR@0.50": 0.443}
    models, _ = table_rows("bev-models")
    assert [r.name for r in models] == ["LSS", "BEVDepth", "BEVFormer", "BEVFormer + depth aux"]
    assert [r.paper.get("reverie", {}).get("rgs") for r in models] == [0.3319, 0.3413, 0.3536, None]
    targets, _ = table_rows("targets")
    assert {r.name: r.paper.get("r2r", {}).get("sr") for r in targets} == {"OBB": 0.74, "AABB": 0.73,
                                                                          "OBB, sincos4": None}  # fmt: skip
    assert targets[2].det.overrides == ("model.box_mode=obb", "model.yaw_code=sincos4")
    assert [r.probe for r in models] == [False, False, False, True]  # the probes: variants without a paper row
    assert [r.probe for r in targets] == [False, False, True]
    assert not any(r.probe for name in TABLES if name != "bev-stores" for r in table_rows(name)[0] if not r.det)
    assert "AABB annotations" in targets[1].paper["note"]


def test_the_shipped_configs_keep_the_run_keys_of_the_recorded_tables():
    """The committed tables' runs (docs/bench_nav) are found again by key: a field added to the navigator's config
    must leave these keys as they were at the field's former value (bsg.runtime.migrations.NAVIGATOR), or every
    table would retrain from scratch. The tables recorded before ``model.pos_init_std`` had 1.0; the default (0.02)
    is new."""
    stores = {"bev": "b", "pano": "p"}
    former = ["model.pos_init_std=1.0"]
    assert nav_key(load_config("nav_demo", former), "reverie", "w", stores) == "1d5e87d655965088"
    assert nav_key(load_config("nav_paper", former), "reverie", "w", stores) == "89b265b7ec717378"
    assert nav_key(load_config("nav_demo"), "reverie", "w", stores) == "64a37687afd2d017"
    assert nav_key(load_config("nav_paper"), "reverie", "w", stores) == "5a6401c81e74c6a3"


def test_a_store_extracted_again_at_another_commit_or_place_keeps_its_digest(tiny_world, tmp_path):
    """The digest ignores where the store came from (code revision, checkpoint / shards / BBoxes.json paths in
    meta.json) and sees what it holds: the features and the rest of meta.json."""
    bev = FakeBev(NavWorld(tiny_world))
    keys = sorted(bev.keys())
    feats = np.stack([bev.get(*k) for k in keys])
    base = {"checkpoint": "../det/best.pt", "git": "1111111", "config": {"model": {"embed_dim": 16}}}

    def store(name, meta, features=feats):
        write_bev_store(tmp_path / name, keys, [features], bev.cell_centres, "float32", meta)
        return store_digest(tmp_path / name)

    first = store("a", base)
    assert store("b", {**base, "git": "2222222-dirty"}) == first
    moved = {**base, "checkpoint": "../../dt40/runs/k/best.pt", "shards": "m3d2", "bboxes": "../world/BBoxes.json",
             "store": "../bev_store"}  # gt-bev --with: the learned store's folder
    assert store("c", moved) == first
    assert store("d", {**base, "config": {"model": {"embed_dim": 32}}}) != first
    changed = feats.copy()
    changed[0, 0, 0] += 1.0
    assert store("e", base, changed) != first


def test_a_world_written_again_with_last_bit_differences_keeps_its_identity(tiny_world, tmp_path):
    """world_identity rounds every number to WORLD_DIGITS significant digits: a world whose floats differ in the last
    bits (another CPU) has another digest and the same identity; another instruction changes both."""
    import shutil

    copy = tmp_path / "w"
    shutil.copytree(tiny_world, copy)
    task = sorted((copy / "tasks").glob("R2R_val_unseen*.json"))[0]
    entries = json.loads(task.read_text())
    entries[0]["distance"] = float(entries[0]["distance"]) * (1 + 1e-15) + 1e-12
    task.write_text(json.dumps(entries))
    assert world_digest(copy, "r2r") != world_digest(tiny_world, "r2r")
    assert world_identity(copy, "r2r") == world_identity(tiny_world, "r2r")
    entries[0]["instructions"][0] += " Then stop."
    task.write_text(json.dumps(entries))
    assert world_identity(copy, "r2r") != world_identity(tiny_world, "r2r")


def test_the_default_switches_are_one_run_in_every_navigator_table(tiny_world, stores):
    base = load_config("nav_demo", NAV)
    world = world_digest(tiny_world, "r2r")
    digests = {k: store_digest(v) for k, v in stores.items()}

    def keys(table, seeds=1):
        out = {}
        for r in NAV_TABLES[table]["rows"]:
            cfgs = row_configs(base, r, seeds)
            out[r.name] = [nav_key(c, "r2r", world, {k: digests[k] for k in needed_stores(c, "r2r", **stores)})
                           for c in cfgs]  # fmt: skip
        return out

    full = keys("components")["full model"]
    assert full == keys("neighbourhood")["Omega^n=9"] == keys("bev-update")["w/ BEV updating"]
    assert full == keys("decision")["full model (both, gaussian)"]
    assert keys("components")["basic agent"] == keys("decision")["basic agent"]
    two = keys("components", 2)
    assert two["full model"][0] == full[0] != two["full model"][1]  # seeds differ
    assert two["w/o detection"] == two["full model"]  # given the same store: the untrained one is made by the run
    assert len({k for ks in two.values() for k in ks}) == 6
    (cfg,) = row_configs(base, NAV_TABLES["components"]["rows"][3], 1)
    threads = load_config("nav_demo", [*NAV, "train.threads=2"])
    used = {k: digests[k] for k in needed_stores(cfg, "r2r", **stores)}
    assert nav_key(threads, "r2r", world, used) == full[0]  # an execution setting, not in the key
    assert nav_key(cfg, "r2r", world, {**used, "bev": "other"}) != full[0]
    assert nav_key(cfg, "reverie", world, used) != full[0]
    assert set(needed_stores(cfg, "r2r", **stores)) == {"bev", "pano"}  # no objects on R2R
    (pano,) = row_configs(base, NAV_TABLES["components"]["rows"][0], 1)
    assert set(needed_stores(pano, "reverie", **stores)) == {"pano", "objects"}


def test_every_navigator_table_end_to_end_shared_runs_and_no_recompute(tiny_world, built, stores, tmp_path,
                                                                        monkeypatch, capsys):  # fmt: skip
    torch.set_num_threads(1)
    out = tmp_path / "ablate"
    args = _args("components", tiny_world, out, stores, "--shards", str(built), "--det-config", "det_tiny")
    assert bsg_main(args) == 0
    assert "4 navigator runs, 4 distinct: 0 finished, 0 to resume, 4 to train" in capsys.readouterr().out
    base = load_config("nav_demo", NAV)
    results = {"components": json.loads((out / "components.json").read_text())}
    for table in ("neighbourhood", "bev-update", "decision"):
        results[table], _ = run_ablation(table, base, "r2r", str(tiny_world), out, seeds=1, **stores, **QUIET)
        write_table(results[table], out)
    # 4 + 2 (Omega^n 4, 16) + 1 (w/o BEV updating) + 5 (graph, grid, grid uniform, both uniform, learned fusion):
    # shared rows once
    assert len(list(out.glob("runs/*/eval/val_unseen.json"))) == 12
    curves = list(out.glob("runs/*/learning_curve.png"))  # each run's, as train-nav writes it
    assert len(curves) == 12 and all(p.read_bytes()[:4] == b"\x89PNG" for p in curves)
    full = results["components"]["rows"][3]["runs"]
    assert full == results["neighbourhood"]["rows"][1]["runs"] == results["bev-update"]["rows"][1]["runs"]
    assert full == results["decision"]["rows"][5]["runs"]
    assert results["decision"]["rows"][0]["runs"] == results["components"]["rows"][0]["runs"]
    for table, result in results.items():
        assert TABLE_KEYS <= set(result) and result["metrics"] == ["sr", "spl"] and result["table"] == table
        assert [r["name"] for r in result["rows"]] == [r.name for r in NAV_TABLES[table]["rows"]]
        for row in result["rows"]:
            assert ROW_KEYS <= set(row) and set(row["mean"]) == set(row["std"]) == {"sr", "spl"}
            (seed,) = row["per_seed"]
            assert {"seed", "run", "config", "checkpoint", "eval", "metrics", "summary"} <= set(seed)
            assert all(0.0 <= v <= 1.0 for v in seed["metrics"].values())
            assert {"tl", "ne", "osr"} <= set(seed["summary"]) and seed["summary"]["sr"] == seed["metrics"]["sr"]
            for rel in (*row["configs"], *row["checkpoints"], seed["eval"]):
                assert not rel.startswith("/") and (out / rel).is_file()
        assert (out / f"{table}.png").read_bytes()[:4] == b"\x89PNG"
        # inputs recorded relative to the table's folder (the test passes absolute paths): no absolute path inside
        assert (out / result["world"]["path"]).resolve() == Path(tiny_world).resolve()
        for name, store in result["stores"].items():
            assert not store["path"].startswith("/") and (out / store["path"]).resolve() == Path(stores[name]).resolve()
        assert f"# {table}: r2r val_unseen" in (out / f"{table}.md").read_text()
    wo = results["components"]["rows"][2]
    assert wo["bev"] == "untrained" and wo["per_seed"][0]["bev_store"].startswith("det/untrained/")
    meta = json.loads((out / wo["per_seed"][0]["bev_store"] / "meta.json").read_text())
    assert meta["checkpoint"].startswith("untrained") and meta["config"]["model"]["embed_dim"] == 32  # det_tiny
    assert results["components"]["rows"][0]["paper"] == {"sr": 0.7152, "spl": 0.6036}
    assert "| Omega^n=4 | `policy.node_cells=4` | 1 |" in (out / "neighbourhood.md").read_text()

    # a rerun recomputes nothing: training, navigating and the untrained store would fail
    def boom(*a, **k):
        raise AssertionError("recomputed")

    before = _mtimes(out)
    curve = out / full[0] / "learning_curve.png"  # a run of the components table, which the CLI reruns below
    curve.unlink()  # a finished run without its curve (an older ablate) gets it on the rerun
    monkeypatch.setattr(ablate, "train_nav", boom)
    monkeypatch.setattr(ablate, "navigate", boom)
    monkeypatch.setattr("bsg.writers.bev.extract", boom)
    assert bsg_main(args) == 0
    assert "ran: 0 navigator trainings, 0 navigations, 0 evaluations" in capsys.readouterr().out
    assert curve.read_bytes()[:4] == b"\x89PNG"
    for table in ("neighbourhood", "bev-update", "decision"):
        again, steps = run_ablation(table, base, "r2r", str(tiny_world), out, seeds=1, **stores, **QUIET)
        assert (steps.trained, steps.navigated, steps.evaluated) == (0, 0, 0) and again == results[table]
    assert json.loads((out / "components.json").read_text()) == results["components"] and _mtimes(out) == before


def test_an_interrupted_run_resumes_and_finished_ones_are_kept(tiny_world, stores, tmp_path):
    torch.set_num_threads(1)
    base = load_config("nav_demo", [*NAV, "train.max_steps=2"])
    out = tmp_path / "ablate"
    run = dict(seeds=1, **stores, **QUIET)
    first, steps = run_ablation("bev-update", base, "r2r", str(tiny_world), out, only=("w/ BEV updating",), **run)
    assert steps.trained == 1
    kept = out / first["rows"][0]["runs"][0]
    before = {p: p.stat().st_mtime_ns for p in kept.rglob("*") if p.is_file()}
    # the other row killed mid-training: a run folder with last.pt after step 1, run.json not finished
    (cfg,) = row_configs(base, NAV_TABLES["bev-update"]["rows"][0], 1)
    used = needed_stores(cfg, "r2r", **stores)
    key = nav_key(cfg, "r2r", world_digest(tiny_world, "r2r"), {k: store_digest(v) for k, v in used.items()})
    folder = out / "runs" / key
    train(cfg, tiny_world, "r2r", open_stores(used["bev"], used["pano"], None), folder, stop_after=1, progress=False,
          echo=lambda s: None)  # fmt: skip
    assert not json.loads((folder / "run.json").read_text())["finished"]
    result, steps = run_ablation("bev-update", base, "r2r", str(tiny_world), out, **run)
    assert (steps.trained, steps.navigated, steps.evaluated) == (1, 1, 1)
    assert result["rows"][0]["runs"] == [f"runs/{key}"] and result["rows"][1] == first["rows"][0]
    assert json.loads((folder / "run.json").read_text())["finished"]
    records = [json.loads(line) for line in open(folder / "log.jsonl")]
    assert [r["step"] for r in records if "loss" in r] == [1, 2]  # step 1 kept, step 2 trained on resume
    assert {p: p.stat().st_mtime_ns for p in kept.rglob("*") if p.is_file()} == before


def test_a_longer_run_grows_from_a_shorter_finished_one_exactly(tiny_world, stores, tmp_path):
    """The same table at 4 steps after 2: the 4-step run starts as a copy of the 2-step run (constant rate after
    warm-up, nav_demo's) and ends with the log and weights of a 4-step run trained from scratch; the 2-step run is
    left as it was. Under a cosine schedule the longer run trains from the start."""
    torch.set_num_threads(1)
    out, lines = tmp_path / "ablate", []
    run = dict(seeds=1, only=("w/ BEV updating",), **stores, echo=lines.append)
    nav = [*NAV, "train.eval_every=2"]  # the short run's end validation is one the long run makes too
    short, _ = run_ablation("bev-update", load_config("nav_demo", [*nav, "train.max_steps=2"]), "r2r",
                            str(tiny_world), out, **run)  # fmt: skip
    short_run = out / short["rows"][0]["runs"][0]
    before = {p: p.stat().st_mtime_ns for p in short_run.rglob("*") if p.is_file()}
    four = load_config("nav_demo", [*nav, "train.max_steps=4"])
    assert four.optim.min_lr_ratio == 1.0
    (cfg,) = row_configs(four, NAV_TABLES["bev-update"]["rows"][1], 1)
    used = needed_stores(cfg, "r2r", **stores)
    key = nav_key(cfg, "r2r", world_digest(tiny_world, "r2r"), {k: store_digest(v) for k, v in used.items()})
    (out / "runs" / key).mkdir()  # a 4-step run stopped before its first checkpoint: replaced by the grown one
    (out / "runs" / key / "log.jsonl").write_text('{"step": 1, "loss": 1.0}\n')
    lines.clear()
    grown, steps = run_ablation("bev-update", four, "r2r", str(tiny_world), out, **run)
    assert steps.trained == 1 and "1 to train (1 of them grown from a shorter finished run)" in lines[0]
    long_run = out / grown["rows"][0]["runs"][0]
    assert long_run != short_run and long_run.name == key
    assert json.loads((long_run / "ablate.json").read_text())["grown_from"] == short_run.name
    assert {p: p.stat().st_mtime_ns for p in short_run.rglob("*") if p.is_file()} == before

    scratch, _ = run_ablation("bev-update", four, "r2r", str(tiny_world), tmp_path / "scratch", **run)
    fresh = tmp_path / "scratch" / scratch["rows"][0]["runs"][0]
    assert fresh.name == long_run.name and "grown_from" not in json.loads((fresh / "ablate.json").read_text())

    def log(folder):
        return [{k: v for k, v in json.loads(x).items() if k != "wall_s"} for x in open(folder / "log.jsonl")]

    assert log(long_run) == log(fresh) and [r["step"] for r in log(fresh) if "loss" in r] == [1, 2, 3, 4]
    a, b = (torch.load(f / "last.pt", weights_only=False)["model"] for f in (long_run, fresh))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert grown["rows"][0]["mean"] == scratch["rows"][0]["mean"]

    # the 4-step run grows again into one with the plateau stop from step 4 on (capped at 8): as from scratch
    flat = load_config("nav_demo", [*nav, "train.max_steps=8", "train.until_flat=4"])
    lines.clear()
    to_plateau, _ = run_ablation("bev-update", flat, "r2r", str(tiny_world), out, **run)
    plateau_run = out / to_plateau["rows"][0]["runs"][0]
    assert json.loads((plateau_run / "ablate.json").read_text())["grown_from"] == long_run.name
    scratch_flat, _ = run_ablation("bev-update", flat, "r2r", str(tiny_world), tmp_path / "scratch", **run)
    flat_fresh = tmp_path / "scratch" / scratch_flat["rows"][0]["runs"][0]
    assert log(plateau_run) == log(flat_fresh)
    ends = [json.loads((f / "run.json").read_text()) for f in (plateau_run, flat_fresh)]
    assert ends[0]["steps"] == ends[1]["steps"] and ends[0]["stopped_by"] == ends[1]["stopped_by"]
    assert ends[0]["stopped_by"] in ("flat", "max_steps") and 4 <= ends[0]["steps"] <= 8

    for change in (["optim.min_lr_ratio=0.5"], ["train.eval_every=3"]):  # cosine; 2 steps end off the validations
        run_ablation("bev-update", load_config("nav_demo", [*nav, *change, "train.max_steps=2"]), "r2r",
                     str(tiny_world), out, **run)  # fmt: skip
        lines.clear()
        other, _ = run_ablation("bev-update", load_config("nav_demo", [*nav, *change, "train.max_steps=4"]), "r2r",
                                str(tiny_world), out, **run)  # fmt: skip
        assert "grown" not in lines[0]
        assert "grown_from" not in json.loads((out / other["rows"][0]["runs"][0] / "ablate.json").read_text())


def test_a_run_another_process_completes_is_waited_for_not_trained_twice(tmp_path):
    """Two ablates on one folder: the run whose lock another holds is waited for, then read, not trained again."""
    import threading
    import time

    run, lines, done = tmp_path / "runs" / "k", [], []
    holder = ablate.run_lock(run)
    holder.__enter__()  # the other process, completing the run
    assert ablate.is_locked(run) and not ablate.is_locked(tmp_path / "runs" / "other")
    spec = ablate.NavRun("k", None, {}, {})  # nothing of it is read when the run is complete
    waiter = threading.Thread(target=lambda: done.append(
        ablate.complete_nav_run(spec, "", "r2r", tmp_path, echo=lines.append)))  # fmt: skip
    waiter.start()
    for _ in range(100):
        if lines:
            break
        time.sleep(0.05)
    assert lines == ["  runs/k: another process is completing it; waiting for it"] and waiter.is_alive()
    (run / "eval").mkdir(parents=True)
    (run / "eval" / "val_unseen.json").write_text(json.dumps({"summary": {"sr": 0.5}}))
    holder.__exit__(None, None, None)
    waiter.join(10)
    ((summary, steps),) = done
    assert summary == {"sr": 0.5} and (steps.trained, steps.navigated, steps.evaluated) == (0, 0, 0)
    assert not ablate.is_locked(run)


def test_which_finished_runs_are_the_first_steps_of_a_longer_one():
    """A finished run is a prefix of another when the other's plateau stop could not have ended it sooner."""

    def key(max_steps, until_flat=0):
        train = {"max_steps": max_steps, "eval_every": 100, "log_every": 50}
        return {"config": {"train": train | ({"until_flat": until_flat} if until_flat else {})}}

    done = {"finished": True, "stopped_by": "max_steps", "steps": 3000}
    assert ablate._prefix_of(key(3000), done, key(8000))
    assert ablate._prefix_of(key(3000), done, key(8000, 3000))  # checked from 3000 on: at the resume
    assert not ablate._prefix_of(key(3000), done, key(8000, 2000))  # would it have stopped at 2000-2900? unknown
    assert ablate._prefix_of(key(5000, 2000), done | {"steps": 5000}, key(8000, 2000))  # checked up to 5000
    assert not ablate._prefix_of(key(5000, 2000), done | {"steps": 5000}, key(8000, 1000))
    flat = {"finished": True, "stopped_by": "flat", "steps": 3400}
    assert ablate._prefix_of(key(8000, 3000), flat, key(6000, 3000))  # the same stop: it ends at 3400 again
    assert ablate._prefix_of(key(8000, 3000), flat, key(9000))  # no stop: it goes on from 3400
    assert not ablate._prefix_of(key(8000, 3000), flat, key(3400))  # not shorter
    assert not ablate._prefix_of(key(3000), done | {"stopped_by": "time budget"}, key(8000))
    assert not ablate._prefix_of(key(3000), done | {"steps": 3050}, key(8000))  # ends off the validations


def test_a_committed_run_record_resumes_a_table_in_a_fresh_folder(tiny_world, stores, tmp_path, monkeypatch):
    """What ``--export`` records (the table; per run config, log, run.json, eval, no checkpoints, in one archive) is,
    restored into a new table folder, a finished run there."""
    torch.set_num_threads(1)
    base = load_config("nav_demo", [*NAV, "train.max_steps=2"])
    run = dict(seeds=1, only=("w/ BEV updating",), **stores, **QUIET)
    first, _ = run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "a", **run)
    (name,) = first["rows"][0]["runs"]
    (entry,) = first["rows"][0]["per_seed"]
    assert (entry["steps"], entry["best_step"]) == (2, 2)  # max_steps 2, validated at the end
    logged = [json.loads(line) for line in (tmp_path / "a" / name / "log.jsonl").read_text().splitlines()]
    assert entry["curve"] == [[r["step"], r["val/sr"], r["val/spl"]] for r in logged if "val/sr" in r] != []
    docs = tmp_path / "docs"
    assert export_records(first, write_table(first, tmp_path / "a"), tmp_path / "a", docs) == [name]
    assert sorted(p.name for p in docs.iterdir()) == ["bev-update.json", "bev-update.md", "bev-update.png", RECORDS]
    members = read_archive(docs / RECORDS)
    assert {f"{name}/{f}" for f in ("config.yaml", "log.jsonl", "run.json", "eval/val_unseen.json")} <= set(members)
    assert not [m for m in members if m.endswith(".pt")] and (tmp_path / "a" / name / "best.pt").is_file()
    assert members[f"{name}/run.json"] == (tmp_path / "a" / name / "run.json").read_bytes()
    assert unpack(docs / RECORDS, tmp_path / "b") == (len(members), 0)

    def boom(*a, **k):
        raise AssertionError("a restored record was recomputed")

    monkeypatch.setattr(ablate, "train_nav", boom)
    monkeypatch.setattr(ablate, "navigate", boom)
    again, steps = run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "b", **run)
    assert (steps.trained, steps.navigated, steps.evaluated) == (0, 0, 0)
    assert again["rows"][0]["mean"] == first["rows"][0]["mean"]
    with pytest.raises(InputError, match="no best.pt or last.pt .* test cannot be scored"):
        run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "b", split="test", **run)


def test_an_unscorable_record_stops_the_table_before_any_run_is_scored(tiny_world, stores, tmp_path):
    """Restored records without checkpoints cannot navigate a new split: the error comes before the scorable runs
    beside them are navigated, so nothing is left half done."""
    import shutil

    torch.set_num_threads(1)
    base = load_config("nav_demo", [*NAV, "train.max_steps=2"])
    run = dict(seeds=2, only=("w/ BEV updating",), **stores, **QUIET)
    first, _ = run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "a", **run)
    scorable, bare = first["rows"][0]["runs"]  # in the order the runs are completed
    export_records(first, write_table(first, tmp_path / "a"), tmp_path / "a", tmp_path / "docs")
    unpack(tmp_path / "docs" / RECORDS, tmp_path / "b")
    shutil.copy(tmp_path / "a" / scorable / "best.pt", tmp_path / "b" / scorable / "best.pt")
    with pytest.raises(InputError, match=f"{bare.split('/')[-1]}: finished but has no best.pt or last.pt"):
        run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "b", split="test", **run)
    assert not (tmp_path / "b" / scorable / "eval" / "test.json").exists()
    assert not (tmp_path / "b" / scorable / "submission").exists()


def test_shuffled_instructions_score_the_finished_runs_into_their_own_files(tiny_world, stores, tmp_path, monkeypatch,
                                                                          capsys):  # fmt: skip
    """``--instructions shuffled``: the trained runs navigate again with other paths' instructions (the vision-only
    probe) into ``<split>-shuffled`` files and ``<table>-shuffled.*``; nothing retrains, the table it probes is kept."""
    torch.set_num_threads(1)
    out = tmp_path / "ablate"
    args = _args("bev-update", tiny_world, out, stores, "--rows", "w/ BEV updating")
    assert bsg_main(args) == 0
    given = json.loads((out / "bev-update.json").read_text())
    (run,) = given["rows"][0]["runs"]
    read = []
    real = ablate.navigate

    def recording(*a, **k):
        read.append(k.get("instructions"))
        return real(*a, **k)

    monkeypatch.setattr(ablate, "train_nav", lambda *a, **k: (_ for _ in ()).throw(AssertionError("retrained")))
    monkeypatch.setattr(ablate, "navigate", recording)
    capsys.readouterr()
    assert bsg_main([*args, "--instructions", "shuffled"]) == 0
    assert "ran: 0 navigator trainings, 1 navigations, 1 evaluations" in capsys.readouterr().out
    assert read == ["shuffled"]
    probe = json.loads((out / "bev-update-shuffled.json").read_text())
    assert probe["instruction_mode"] == "shuffled" and given["instruction_mode"] == "given"
    assert probe["rows"][0]["per_seed"][0]["eval"] == f"{run}/eval/val_unseen-shuffled.json"
    record = json.loads((out / run / "eval" / "val_unseen-shuffled.json").read_text())
    assert record["instruction_mode"] == "shuffled"
    assert (out / run / "submission" / "val_unseen-shuffled.json").is_file()
    assert "instructions shuffled" in (out / "bev-update-shuffled.md").read_text().splitlines()[0]
    assert json.loads((out / "bev-update.json").read_text()) == given  # the probed table is not rewritten


def _regenerated(stores: dict, root, scale: float = 1.0 + 1e-6, meta: dict | None = None) -> dict:
    """Copies of the test stores whose features differ in the last bits (another CPU's extraction), same meta.json
    but what the writer derives from the data, unless ``meta`` replaces it."""
    import shutil

    out = {}
    for kind, src in stores.items():
        dst = root / kind
        shutil.copytree(src, dst)
        feats = np.load(dst / "features.npy")
        np.save(dst / "features.npy", (feats * scale).astype(feats.dtype))
        if meta is not None:
            info = json.loads((dst / "meta.json").read_text())
            (dst / "meta.json").write_text(json.dumps({**info, **meta}))
        out[kind] = str(dst)
    return out


def test_adopt_moves_committed_records_to_the_keys_of_regenerated_stores(tiny_world, stores, tmp_path, monkeypatch):
    """Records trained on stores with other bytes but the same identity: not found by key; ``adopt`` moves each
    (pretraining first, then the run finetuned from it) to the new key and the table marks it; stores of another
    identity adopt nothing."""
    import shutil

    torch.set_num_threads(1)
    base = load_config("nav_demo", [*NAV, "train.max_steps=2"])
    run = dict(seeds=1, pre_base=load_pretrain_config("pretrain_demo", PRE))
    first, _ = run_ablation("pretraining", base, "r2r", str(tiny_world), tmp_path / "a", **stores, **run, **QUIET)
    docs = tmp_path / "docs"
    export_records(first, write_table(first, tmp_path / "a"), tmp_path / "a", docs)
    new = _regenerated(stores, tmp_path / "new")
    assert all(store_digest(new[k]) != store_digest(stores[k]) for k in stores)
    out = tmp_path / "b"
    unpack(docs / RECORDS, out)
    assert (out / "runs").is_dir() and (out / "pretrain").is_dir()
    lines = []
    echo = {"echo": lines.append}
    run_ablation("pretraining", base, "r2r", str(tiny_world), out, **new, **run, dry_run=True, **echo)
    assert "0 finished" in lines[0] and "2 to train" in lines[0]
    other = _regenerated(stores, tmp_path / "other", meta={"config": {"model": {"embed_dim": 99}}})
    lines.clear()
    run_ablation("pretraining", base, "r2r", str(tiny_world), out, **other, **run, dry_run=True, adopt=True, **echo)
    assert "--adopt: 0 records would be adopted" in lines
    elsewhere = tmp_path / "c"  # the same records from another world (its identity recorded)
    shutil.copytree(out, elsewhere)
    for record in elsewhere.glob("*/*/ablate.json"):
        record.write_text(json.dumps({**json.loads(record.read_text()), "world_identity": "another world"}))
    lines.clear()
    run_ablation("pretraining", base, "r2r", str(tiny_world), elsewhere, **new, **run, dry_run=True, adopt=True, **echo)
    assert "--adopt: 0 records would be adopted" in lines

    def boom(*a, **k):
        raise AssertionError("an adopted record was recomputed")

    monkeypatch.setattr(ablate, "train_nav", boom)
    monkeypatch.setattr(ablate, "navigate", boom)
    monkeypatch.setattr("bsg.navigator.pretrain.pretrain", boom)
    lines.clear()
    again, steps = run_ablation("pretraining", base, "r2r", str(tiny_world), out, **new, **run, adopt=True, **echo)
    assert "--adopt: 3 records adopted" in lines  # the pretraining and the two finetuned runs (scratch, pretrained)
    assert (steps.pretrained, steps.trained, steps.navigated) == (0, 0, 0)
    assert [r["mean"] for r in again["rows"]] == [r["mean"] for r in first["rows"]]
    old_runs = [e["run"] for r in first["rows"] for e in r["per_seed"]]
    new_entries = [e for r in again["rows"] for e in r["per_seed"]]
    assert [e["run"] for e in new_entries] != old_runs
    assert ["runs/" + e["adopted_from"] for e in new_entries] == old_runs
    pretrained = new_entries[1]
    record = json.loads((out / pretrained["run"] / "ablate.json").read_text())
    assert record["init"] == Path(pretrained["pretrain_run"]).name != record["adopted"]["init"]
    assert record["stores"] == {k: store_digest(new[k]) for k in ("bev", "pano")}
    assert record["world_identity"] == world_identity(tiny_world, "r2r")
    init = json.loads((out / pretrained["run"] / "run.json").read_text())["init"]
    assert (out / pretrained["run"] / init).resolve() == (out / pretrained["pretrain_run"] / "best.pt").resolve()
    assert "adopted (`--adopt`)" in markdown(again)
    # adopted runs are finished runs of the new key: a second pass finds them without --adopt
    lines.clear()
    run_ablation("pretraining", base, "r2r", str(tiny_world), out, **new, **run, dry_run=True, **echo)
    assert "2 finished" in lines[0]


def test_pretraining_table_finetunes_every_seed_from_a_content_addressed_pretraining(tiny_world, stores, tmp_path):
    torch.set_num_threads(1)
    base = load_config("nav_demo", [*NAV, "train.max_steps=2"])
    out = tmp_path / "ablate"
    run = dict(seeds=2, pre_base=load_pretrain_config("pretrain_demo", PRE), **stores, **QUIET)
    result, steps = run_ablation("pretraining", base, "r2r", str(tiny_world), out, **run)
    assert (steps.pretrained, steps.trained) == (1, 4)
    scratch, pretrained = result["rows"]
    assert (scratch["init"], pretrained["init"]) == ("", "pretrain")
    assert set(scratch["runs"]).isdisjoint(pretrained["runs"])  # same config and seed, another start: another key
    assert all("pretrain_run" not in e for e in scratch["per_seed"])
    (pre_run,) = {e["pretrain_run"] for e in pretrained["per_seed"]}  # both seeds start from the one pretraining
    pre_cfg = yaml.safe_load((out / pre_run / "config.yaml").read_text())
    assert pre_cfg["model"] == to_dict(base.model) and pre_cfg["policy"] == to_dict(base.policy)
    assert pre_cfg["train"]["max_steps"] == 2 and pre_cfg["optim"]["lr"] == 1e-4  # pretrain_demo's, not nav_demo's
    for e in pretrained["per_seed"]:
        init = json.loads((out / e["run"] / "run.json").read_text())["init"]
        assert (out / e["run"] / init).resolve() == (out / pre_run / "best.pt").resolve()
    for e in scratch["per_seed"]:
        assert json.loads((out / e["run"] / "run.json").read_text())["init"] is None
    # the first losses differ only by the start: the pretrained weights against a fresh initialisation
    logs = [(out / r["runs"][0] / "log.jsonl").read_text().splitlines() for r in (scratch, pretrained)]
    first = [json.loads(lines[0])["loss"] for lines in logs]
    assert first[0] != first[1]
    again, steps = run_ablation("pretraining", base, "r2r", str(tiny_world), out, **run)
    assert (steps.pretrained, steps.trained) == (0, 0) and again == result
    # a pretraining run per navigator seed: seed 1 gets its own, seed 0 keeps the one it had
    two, steps = run_ablation("pretraining", base, "r2r", str(tiny_world), out, **{**run, "pre_seeds": 2},
                              only=("pretrained",))  # fmt: skip
    assert (steps.pretrained, steps.trained) == (1, 1)
    assert [e["pretrain_seed"] for e in two["rows"][0]["per_seed"]] == [0, 1]
    assert two["rows"][0]["runs"][0] == pretrained["runs"][0] and two["rows"][0]["runs"][1] != pretrained["runs"][1]
    with pytest.raises(InputError, match="need a pretraining config"):
        run_ablation("pretraining", base, "r2r", str(tiny_world), out, seeds=1, **stores, **QUIET)


def test_bad_input_is_one_line_naming_what_was_expected(tiny_world, stores, tmp_path, capsys):
    cases = [
        (_args("nope", tiny_world, tmp_path, stores), "--table nope: unknown (choose from components, neighbourhood"),
        (_args("z", tiny_world, tmp_path, stores), "need --shards"),
        (_args("components", tiny_world, tmp_path, stores), "w/o detection need --shards"),
        (_args("bev-update", tiny_world, tmp_path, {**stores, "pano": str(tmp_path / "missing")}),
         f"--pano {tmp_path / 'missing'}: no such store"),
        (_args("bev-update", tiny_world, tmp_path, stores, dataset="reverie"), "--objects: required"),
        (_args("bev-update", tiny_world, tmp_path, stores, dataset="r4r"), "--dataset r4r: expected one of r2r"),
        (_args("bev-update", tiny_world, tmp_path, stores, "--rows", "x"), "--rows x: not in table bev-update"),
        (_args("bev-update", tmp_path, tmp_path, stores), "no connectivity folder"),
    ]  # fmt: skip
    for args, expected in cases:
        assert bsg_main(args) == 2
        err = capsys.readouterr().err
        assert expected in err and err.count("\n") == 1, (expected, err)
    with pytest.raises(InputError, match="--depth-shards"):
        run_ablation("bev-models", load_config("nav_demo", NAV), "r2r", str(tiny_world), tmp_path, shards=".",
                     det_base=load_det_config("det_tiny"), **stores)  # fmt: skip
    assert not (tmp_path / "runs").exists()


def test_dry_run_writes_the_configs_and_runs_nothing(tiny_world, stores, tmp_path, capsys):
    args = _args("decision", tiny_world, tmp_path, stores, "--dry-run", "--budget", "paper")
    assert bsg_main(args) == 0
    assert "7 navigator runs, 7 distinct: 0 finished" in capsys.readouterr().out
    configs = sorted((tmp_path / "configs").glob("*.yaml"))
    assert len(configs) == 7 and "max_steps: 1" in configs[0].read_text()  # nav_paper + the tests' --set
    assert not (tmp_path / "runs").exists()
    assert bsg_main([*args, "--adopt"]) == 0  # nothing to adopt in an empty folder, and nothing made
    assert "--adopt: 0 records would be adopted" in capsys.readouterr().out and not (tmp_path / "runs").exists()


def test_seeds_for_gives_one_row_its_own_number_of_seeds(tiny_world, stores, tmp_path, capsys):
    args = _args("decision", tiny_world, tmp_path, stores, "--dry-run", "--seeds", "3", "--rows", "basic agent",
                 "grid only", "--seeds-for", "grid only=1")  # fmt: skip
    assert bsg_main(args) == 0
    assert "2 rows x 1/3 seeds = 4 navigator runs, 4 distinct" in capsys.readouterr().out
    seeds = sorted(yaml.safe_load(p.read_text())["train"]["seed"] for p in (tmp_path / "configs").glob("*.yaml"))
    assert seeds == [0, 0, 1, 2]  # basic agent seeds 0-2, grid only seed 0
    for extra, expected in ((("--seeds-for", "nope=1"), "--seeds-for nope: not in table decision"),
                            (("--seeds-for", "grid only=0"), "--seeds-for grid only=0: expected >= 1"),
                            (("--seeds-for", "grid only"), "--seeds-for grid only: expected NAME=N (a row name")):
        assert bsg_main(_args("decision", tiny_world, tmp_path / "x", stores, "--dry-run", *extra)) == 2
        err = capsys.readouterr().err
        assert expected in err and err.count("\n") == 1, (expected, err)


def test_markdown_shows_percent_mean_std_and_the_paper():
    row = {"name": "a|b", "overrides": ["policy.branch=pano"], "seeds": [0, 1], "runs": ["runs/x", "runs/y"],
           "mean": {"sr": 0.5, "spl": 0.25}, "std": {"sr": 0.1, "spl": 0.0}, "paper": {"sr": 0.7152},
           "per_seed": [{"metrics": {"sr": 0.6, "spl": 0.25}, "summary": {"sr": 0.6, "tl": 8.4}, "steps": 487,
                         "best_step": 400},
                        {"metrics": {"sr": 0.4, "spl": 0.25}, "summary": {"sr": 0.4, "tl": 30.0}, "steps": 2151,
                         "best_step": None}],
           "note": "n"}  # fmt: skip
    md = markdown({"table": "t", "dataset": "r2r", "split": "val_unseen", "source": "Table 4", "paper_note": "p",
                   "metrics": ["sr", "spl"], "det_metrics": [], "rows": [row]})  # fmt: skip
    assert "| SR | SPL | paper SR | seeds' SR / TL (m) | seeds' steps (best) | runs |" in md
    assert ("| a\\|b | `policy.branch=pano` | 2 | 50.00 ± 10.00 | 25.00 ± 0.00 | 71.52 | 60.0 / 8.4, 40.0 / 30.0 | "
            "487 (400), 2151 (-) | runs/x, runs/y |") in md  # fmt: skip
    assert "- a|b: n." in md
    assert "- still rising (the selected checkpoint in the last 20 % of the run): a|b seed 0 (400 of 487);" in md
    assert "seed 1" not in md  # no selected checkpoint recorded: nothing to say
    flat = {**row, "per_seed": [{**row["per_seed"][0], "best_step": 389}, row["per_seed"][1]]}
    assert "still rising" not in markdown({"table": "t", "dataset": "r2r", "split": "val_unseen", "source": "T",
                                           "paper_note": "p", "metrics": ["sr", "spl"], "det_metrics": [],
                                           "rows": [flat]})  # fmt: skip
    single = {**row, "seeds": [0], "runs": ["runs/x"], "per_seed": row["per_seed"][:1],
              "mean": {"sr": 0.6, "spl": 0.25}, "std": {"sr": 0.0, "spl": 0.0}}  # fmt: skip
    md = markdown({"table": "t", "dataset": "r2r", "split": "val_unseen", "source": "Table 4", "paper_note": "p",
                   "metrics": ["sr", "spl"], "det_metrics": [], "rows": [single]})  # fmt: skip
    assert "| 1 | 60.00 | 25.00 | 71.52 |" in md  # one seed: no spread to show


def test_z_table_retrains_the_detector_per_variant(tiny_world, built, stores, tmp_path):
    torch.set_num_threads(1)
    out = tmp_path / "ablate"
    base, det = load_config("nav_demo", NAV), load_det_config("det_tiny", DET)
    result, steps = run_ablation("z", base, "reverie", str(tiny_world), out, shards=str(built), det_base=det,
                                 only=("Z=2", "Z=4"), seeds=1, **stores, **QUIET)  # fmt: skip
    assert (steps.det.trained, steps.det.extracted, steps.trained) == (2, 2, 2)
    assert result["metrics"] == ["sr", "spl", "rgs", "rgspl"] and result["det_metrics"] == list(DET_METRICS)
    assert result["det_base_config"]["train"]["max_steps"] == 2
    for row, variant in zip(result["rows"], DET_VARIANTS["z"]):
        assert ROW_KEYS | {"det_overrides", "det_runs", "det_mean", "det_std"} <= set(row)
        assert row["det_overrides"] == list(variant.overrides) and row["bev"] == "variant"
        assert set(row["det_mean"]) == set(DET_METRICS) and all(0 <= v <= 1 for v in row["det_mean"].values())
        (seed,) = row["per_seed"]
        assert seed["det_run"].startswith("det/runs/") and seed["bev_store"] == f"{seed['det_run']}/bev_store"
        assert (out / seed["det_run"] / "eval" / "val_unseen" / "metrics_summary.json").exists()
        assert set(row["paper"]) == {"sr", "spl", "rgs", "det"} and row["paper"]["det"] == {
            k: v for k, v in variant.paper.items() if k in DET_METRICS
        }
    assert result["rows"][0]["runs"] != result["rows"][1]["runs"]  # another store, another run
    paths = write_table(result, out)
    assert "mAP@0.50" in paths[1].read_text() and paths[2].read_bytes()[:4] == b"\x89PNG"
    _, steps = run_ablation("z", base, "reverie", str(tiny_world), out, shards=str(built), det_base=det,
                            only=("Z=2", "Z=4"), seeds=1, **stores, **QUIET)  # fmt: skip
    assert (steps.det.trained, steps.det.predicted, steps.trained, steps.navigated) == (0, 0, 0, 0)


def test_a_detector_tables_probes_run_only_when_named(tiny_world, built, stores, tmp_path):
    """The paper's rows by default: ``OBB, sincos4`` (no row in the paper) is planned only when --rows names it."""
    base, det = load_config("nav_demo", NAV), load_det_config("det_tiny", DET)
    common = {"shards": str(built), "det_base": det, "seeds": 1, "dry_run": True, **stores}
    for only, planned in (((), ["OBB", "AABB"]), (("OBB, sincos4",), ["OBB, sincos4"])):
        said = []
        run_ablation("targets", base, "r2r", str(tiny_world), tmp_path / "a", only=only, echo=said.append, **common)
        assert [line.split(" seed ")[0].removeprefix("detector ") for line in said if line.startswith("detector ")] \
            == planned, said  # fmt: skip
        assert f"targets: {len(planned)} rows x 1 seed = {len(planned)} navigator runs" in "\n".join(said)


def test_det_shards_trains_the_detectors_on_another_build_and_the_navigator_reads_them_over_its_own(
    tiny_world, built, stores, tmp_path, capsys
):
    """--det-shards: the detector of a row trains on another build (here the tiny world built again with depth, so
    its manifest differs and its images are the same), keyed as ``bsg det-table`` keys it there; the navigator reads
    its BEV store over --shards, and the row holds its scores on both builds."""
    from bsg.experiments.det_table import over_folder, run_key, shards_digest, variant_configs

    torch.set_num_threads(1)
    from build_fixtures import build

    other = tmp_path / "other_build"
    build(tiny_world, other, with_depth=True)
    assert shards_digest(other) != shards_digest(built)
    out, base, det = tmp_path / "ablate", load_config("nav_demo", NAV), load_det_config("det_tiny", DET)
    common = {"shards": str(built), "det_shards": str(other), "det_base": det, "only": ("Z=2",), "seeds": 1,
              "pano": stores["pano"], "bev": stores["bev"], **QUIET}  # fmt: skip
    said = []
    run_ablation("z", base, "r2r", str(tiny_world), out, **{**common, "echo": said.append}, dry_run=True)
    assert not (out / "det").exists() and not (out / "runs").exists()  # a dry run trains and extracts nothing
    (cfg,) = variant_configs(det, DET_VARIANTS["z"][0], 1)
    run = out / "det" / "runs" / run_key(cfg, shards_digest(other))  # bsg det-table's run of it on that build
    rel = Path(os.path.relpath(run, out)).as_posix()
    assert f"detector Z=2 seed {cfg.train.seed}: {rel} (missing; store to extract)" in said
    result, steps = run_ablation("z", base, "r2r", str(tiny_world), out, **common)
    assert (steps.det.trained, steps.det.predicted, steps.det.extracted, steps.trained) == (1, 2, 1, 1)
    said.clear()
    run_ablation("z", base, "r2r", str(tiny_world), out, **{**common, "echo": said.append}, dry_run=True)
    assert f"detector Z=2 seed {cfg.train.seed}: {rel} (finished; store made)" in said
    assert any("1 navigator runs, 1 distinct: 1 finished" in line for line in said)  # the store exists: final keys
    (row,) = result["rows"]
    (seed,) = row["per_seed"]
    assert seed["det_run"] == rel
    over = over_folder(run, built)
    assert seed["bev_store"] == Path(os.path.relpath(over / "bev_store", out)).as_posix()
    assert not (run / "bev_store").exists()  # no store over the build it trained on: the navigator never reads it
    own = json.loads((run / "eval" / "val_unseen" / "metrics_summary.json").read_text())
    on_nav = json.loads((over / "eval" / "val_unseen" / "metrics_summary.json").read_text())
    assert row["det_mean"] == {k: pytest.approx(float(own[k])) for k in DET_METRICS}
    assert row["det_nav_mean"] == {k: pytest.approx(float(on_nav[k])) for k in DET_METRICS}
    assert result["det_shards"] == Path(os.path.relpath(other, out)).as_posix()
    # the store over --shards is that detector's: the same features as `bsg extract-bev` of its checkpoint gives
    checkpoint = next(p for p in (run / "best.pt", run / "last.pt") if p.exists())
    assert bsg_main(["extract-bev", "--ckpt", str(checkpoint), "--shards", str(other), "-o", str(tmp_path / "x"),
                     "--no-progress"]) == 0  # fmt: skip
    got = np.load(over / "bev_store" / "features.npy")
    # same images, same model (float32 sums in another batch order differ in the last bits)
    np.testing.assert_allclose(got, np.load(tmp_path / "x" / "features.npy"), rtol=0, atol=1e-5)
    text = write_table(result, out)[1].read_text()
    assert "detector on the navigation world: mAP@0.25 / mAR@0.25 / mAP@0.50" in text
    assert f"Detectors trained on `{result['det_shards']}`" in text
    _, steps = run_ablation("z", base, "r2r", str(tiny_world), out, **common)  # nothing again
    assert (steps.det.trained, steps.det.predicted, steps.det.extracted, steps.trained) == (0, 0, 0, 0)

    cases = [
        (["--table", "z", "--det-shards", str(tmp_path / "none")], f"--det-shards {tmp_path / 'none'}: no such build"),
        (["--table", "bev-update", "--det-shards", str(other)], "table bev-update trains no detector"),
    ]
    for extra, expected in cases:
        args = _args(extra[1], tiny_world, tmp_path / "y", stores, "--shards", str(built), *extra[2:])
        assert bsg_main(args) == 2
        err = capsys.readouterr().err
        assert expected in err and err.count("\n") == 1, (expected, err)


def test_bev_stores_table_runs_the_full_model_on_given_stores_and_scores_their_detectors(
    tiny_world, built, stores, tmp_path, capsys
):
    from bsg.experiments.det_table import Steps, complete_run

    torch.set_num_threads(1)
    det_run = tmp_path / "detector" / "run"  # a detector trained elsewhere, its BEV store beside it
    det_summary = complete_run(load_det_config("det_tiny", DET), str(built), det_run, "val_unseen", Steps())
    trained = det_run / "bev_store"
    assert (trained / json.loads((trained / "meta.json").read_text())["checkpoint"]).is_file()  # relative to the store
    older = tmp_path / "detector" / "older" / "bev_store"  # a det-table store written before: "best.pt" from the run
    shutil.copytree(trained, older)
    meta = json.loads((older / "meta.json").read_text())
    (older.parent / "best.pt").write_bytes(b"")
    (older / "meta.json").write_text(json.dumps({**meta, "checkpoint": "best.pt"}))
    assert ablate.store_checkpoint(older) == older.parent / "best.pt"
    out, base = tmp_path / "ablate", load_config("nav_demo", NAV)
    given = {"made-up": stores["bev"], "trained": str(trained)}
    common = {"pano": stores["pano"], "objects": stores["objects"], "seeds": 1, **QUIET}

    # without --shards: the navigator rows only, the same runs as the other tables' full model on the same store
    result, steps = run_ablation("bev-stores", base, "r2r", str(tiny_world), out, bev_stores=given, **common)
    assert steps.trained == 2 and steps.det is None and result["det_metrics"] == []
    assert [(r["name"], r["bev"]) for r in result["rows"]] == [("made-up", "store"), ("trained", "store")]
    assert result["rows"][0]["per_seed"][0]["bev_store"] == Path(os.path.relpath(stores["bev"], out)).as_posix()
    assert set(result["bev_stores"]) == set(given)
    assert result["bev_stores"]["trained"]["digest"] == store_digest(trained)
    _, steps = run_ablation("components", base, "r2r", str(tiny_world), out, only=("full model",), bev=stores["bev"],
                            **common)  # fmt: skip
    assert steps.trained == 0  # the components table's full model on that store is the made-up row's run

    # with --shards: each store's detector (its meta.json's checkpoint) scored on the split, beside the row
    only_trained = {"trained": str(trained)}
    result, steps = run_ablation("bev-stores", base, "r2r", str(tiny_world), out, bev_stores=only_trained,
                                 shards=str(built), **common)  # fmt: skip
    assert (steps.trained, steps.det.predicted, steps.det.evaluated) == (0, 1, 1)
    (row,) = result["rows"]
    assert result["det_metrics"] == list(DET_METRICS) and row["det_overrides"] == []
    assert row["det_mean"] == {k: pytest.approx(float(det_summary[k])) for k in DET_METRICS}  # same detector, split
    (seed,) = row["per_seed"]
    assert seed["det_run"].startswith("det/stores/") and (out / seed["det_run"] / "eval" / "val_unseen").is_dir()
    paths = write_table(result, out)
    assert "mAP@0.25" in paths[1].read_text() and paths[2].read_bytes()[:4] == b"\x89PNG"

    # the scores are kept: without the checkpoint (a copied table folder) the table is rebuilt, nothing recomputed
    for ckpt in det_run.glob("*.pt"):
        ckpt.rename(ckpt.with_suffix(".moved"))
    again, steps = run_ablation("bev-stores", base, "r2r", str(tiny_world), out, bev_stores=only_trained,
                                shards=str(built), **common)  # fmt: skip
    assert (steps.trained, steps.det.predicted, steps.det.evaluated) == (0, 0, 0)
    assert again["rows"][0]["det_mean"] == row["det_mean"]
    copied = export_records(result, paths, out, tmp_path / "docs")
    recorded = read_archive(tmp_path / "docs" / RECORDS)
    assert seed["det_run"] in copied and any(m.startswith(f"{seed['det_run']}/eval/val_unseen/") for m in recorded)

    # a store whose detector cannot be found, with --shards: one line naming the file and what was expected
    with pytest.raises(InputError, match=r"meta.json: checkpoint .*no such file \(expected the detector checkpoint"):
        run_ablation("bev-stores", base, "r2r", str(tiny_world), out, bev_stores={"made-up": stores["bev"]},
                     shards=str(built), **common)  # fmt: skip
    cases = [
        (["--bev-store", "x"], "--bev-store x: expected NAME=PATH"),
        (["--bev-store", f"a={stores['bev']}", "--bev-store", f"a={stores['bev']}"], "row name 'a' given twice"),
        (["--bev-store", f"a={tmp_path / 'none'}"], f"--bev-store a={tmp_path / 'none'}: no BEV store there"),
        ([], "--table bev-stores: needs --bev-store NAME=PATH"),
    ]
    for extra, expected in cases:
        assert bsg_main(_args("bev-stores", tiny_world, tmp_path / "x", stores, *extra)) == 2
        err = capsys.readouterr().err
        assert expected in err and err.count("\n") == 1, (expected, err)
    assert bsg_main(_args("bev-update", tiny_world, tmp_path / "x", stores, "--bev-store", f"a={stores['bev']}")) == 2
    assert "--bev-store: only for --table bev-stores" in capsys.readouterr().err


@pytest.mark.slow
def test_jobs_run_side_by_side_in_processes(tiny_world, stores, tmp_path):
    base = load_config("nav_demo", [*NAV, "train.threads=0"])
    out = tmp_path / "ablate"
    result, steps = run_ablation("neighbourhood", base, "r2r", str(tiny_world), out, seeds=2, jobs=2, **stores,
                                 **QUIET)  # fmt: skip
    assert steps.trained == 6 and len(list(out.glob("runs/*/eval/val_unseen.json"))) == 6
    assert all(len(r["per_seed"]) == 2 for r in result["rows"])
    assert "threads: 1" in (out / result["rows"][0]["configs"][0]).read_text()
    single, steps = run_ablation("neighbourhood", base, "r2r", str(tiny_world), out, seeds=2, **stores, **QUIET)
    assert steps.trained == 0 and single == result


class _FakeRay:
    """Ray's calls that ``--executor ray`` makes, run in this process: the tasks it was given and its init."""

    def __init__(self):
        self.inits, self.tasks = [], []

    def is_initialized(self):
        return bool(self.inits)

    def init(self, **kwargs):
        self.inits.append(kwargs)

    def remote(self, num_cpus):
        assert num_cpus == 1

        def wrap(fn):
            return type("Remote", (), {"remote": staticmethod(lambda args: self.tasks.append(args) or (fn, args))})

        return wrap

    def wait(self, refs, num_returns):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        fn, args = ref
        return fn(args)


def test_executor_ray_spreads_the_pending_runs_as_tasks_and_needs_ray(tiny_world, stores, tmp_path, monkeypatch):
    base = load_config("nav_demo", NAV)
    threads = torch.get_num_threads()
    monkeypatch.setitem(sys.modules, "ray", None)  # not installed: a one-line error before any work
    with pytest.raises(InputError, match="--executor ray needs Ray, which is not installed"):
        run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "a", seeds=1, executor="ray", **stores,
                     **QUIET)  # fmt: skip
    assert not (tmp_path / "a").exists()
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    try:
        result, steps = run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "a", seeds=1, jobs=2,
                                     executor="ray", **stores, **QUIET)  # fmt: skip
    finally:
        torch.set_num_threads(threads)
    assert steps.trained == 2 and len(fake.tasks) == 2 and fake.inits[0]["num_cpus"] == 2
    assert all(spec.cfg.train.threads == 1 for spec, *_ in fake.tasks)
    local, steps = run_ablation("bev-update", base, "r2r", str(tiny_world), tmp_path / "a", seeds=1, **stores, **QUIET)
    assert steps.trained == 0 and local == result
