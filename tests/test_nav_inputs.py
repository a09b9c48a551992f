"""Wrong inputs on the navigator's paths: one line, exit 2, nothing written.

Stores checked against themselves when they open (meta.json against the arrays) and against the checkpoint a
command continues, starts from or evaluates (kind, width, views, cells, grid); stores replaced as a whole (a kill
leaves the old store or the new one); REVERIE without an object store; an empty instruction file; a failed run
leaves no stub folder.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from nav_fixtures import TINY_NAVIGATOR, FakeBev, FakePano

from bsg.cli import main as bsg
from bsg.features import BevStore, PanoStore, write_bev_store, write_pano_store
from bsg.features import folder as folder_module
from bsg.features.folder import stale_temporaries
from bsg.nav.world import NavWorld
from m3d2.errors import FormatError, InputError

RUN_SETTINGS = [*TINY_NAVIGATOR, "train.max_steps=2", "train.batch_size=2", "train.eval_every=2",
                "train.ckpt_every=1", "train.log_every=1", "data.val_episodes=2"]


def _keys(store) -> list[tuple[str, str]]:
    return sorted(store.keys())


def write_bev(root: Path, world: NavWorld, dim: int = 8, grid=(11, 11)) -> Path:
    fake = FakeBev(world, dim)
    keys = _keys(fake)
    meta = {"grid": {"bev_h": grid[0], "bev_w": grid[1]}}
    write_bev_store(root, keys, [np.stack([fake.get(*k) for k in keys])], fake.cell_centres, "float32", meta)
    return root


def write_pano(root: Path, world: NavWorld, dim: int = 8, only: int | None = None) -> Path:
    fake = FakePano(world, dim)
    keys = _keys(fake)[:only]
    angles = np.stack([fake.angles(*k) for k in keys])
    write_pano_store(root, keys, [np.stack([fake.get(*k) for k in keys])], angles, "float32", {})
    return root


@pytest.fixture(scope="module")
def setup(tiny_world, tmp_path_factory):
    """Stores of width 8 (and a panoramic one of width 6), and a finished two-step train-nav run on the former."""
    root = tmp_path_factory.mktemp("nav_inputs")
    world = NavWorld(tiny_world)
    stores = {"bev": write_bev(root / "bev", world), "pano": write_pano(root / "pano", world),
              "pano6": write_pano(root / "pano6", world, dim=6)}
    run = root / "run"
    args = ["train-nav", "--dataset", "r2r", "--data", str(tiny_world), "--bev", str(stores["bev"]), "--pano",
            str(stores["pano"]), "--out", str(run), "--config", "nav_demo", "--no-progress"]
    assert bsg(args + [x for s in RUN_SETTINGS for x in ("--set", s)]) == 0
    return world, stores, run


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


# -- a store against itself -----------------------------------------------------------------------------------------
def test_a_store_whose_meta_disagrees_with_its_arrays_does_not_open(setup, tmp_path):
    world, stores, _ = setup
    cases = {
        "shape": lambda m: {**m, "shape": [m["shape"][0], 121, 32]},
        "dtype": lambda m: {**m, "dtype": "float16"},
        "views": lambda m: {**m, "views": 36},
    }
    for field, change in cases.items():
        store = tmp_path / field
        shutil.copytree(stores["pano"], store)
        meta = json.loads((store / "meta.json").read_text())
        (store / "meta.json").write_text(json.dumps(change(meta)))
        with pytest.raises(FormatError, match=f"meta.json: field '{field}'.*write it again with 'bsg extract-pano'"):
            PanoStore(store)
    bev = tmp_path / "grid"
    shutil.copytree(stores["bev"], bev)
    meta = json.loads((bev / "meta.json").read_text())
    (bev / "meta.json").write_text(json.dumps({**meta, "grid": {"bev_h": 10, "bev_w": 10}}))
    with pytest.raises(FormatError, match="field 'grid': expected bev_h x bev_w = 121 cells"):
        BevStore(bev)
    (bev / "meta.json").write_text("{not json")
    with pytest.raises(FormatError, match="meta.json: field 'json': expected a JSON object"):
        BevStore(bev)


def test_a_store_with_a_broken_index_or_array_does_not_open(setup, tmp_path):
    _, stores, _ = setup
    store = tmp_path / "p"
    shutil.copytree(stores["pano"], store)
    n = len(PanoStore(store))
    rows = pa.table({"scan": ["a"] * n, "viewpoint": [str(i) for i in range(n)], "row": list(range(1, n + 1))})
    pq.write_table(rows, store / "index.parquet")
    with pytest.raises(FormatError, match=f"index.parquet: field 'row': expected rows 0..{n - 1}"):
        PanoStore(store)
    (store / "index.parquet").write_bytes(b"PAR1 not a table")
    with pytest.raises(FormatError, match="index.parquet: field 'table'"):
        PanoStore(store)
    shutil.copy(stores["pano"] / "index.parquet", store / "index.parquet")
    data = (store / "features.npy").read_bytes()
    (store / "features.npy").write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(FormatError, match="features.npy: field 'array'"):
        PanoStore(store)


# -- a store replaced as a whole ------------------------------------------------------------------------------------
KILLED_WRITER = """
import os, signal, sys
import numpy as np
from bsg.features import write_pano_store

def batches():
    yield np.full((1, 18, 6), 2.0, np.float32)
    os.kill(os.getpid(), signal.SIGKILL)  # killed in the middle of the features

keys = [("s", "a"), ("s", "b")]
write_pano_store(sys.argv[1], keys, batches(), np.zeros((2, 18, 2)), "float32", {"writer": "new"})
"""


def test_a_killed_store_writer_leaves_the_old_store_and_the_next_write_removes_its_temporaries(tmp_path):
    root = tmp_path / "store"
    keys = [("s", "a"), ("s", "b")]
    write_pano_store(root, keys, [np.ones((2, 18, 4), np.float32)], np.zeros((2, 18, 2)), "float32", {"w": "old"})
    script = tmp_path / "writer.py"
    script.write_text(textwrap.dedent(KILLED_WRITER))
    proc = subprocess.run([sys.executable, str(script), str(root)], capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    old = PanoStore(root)  # the old store, whole: its meta and its arrays
    assert old.meta["w"] == "old" and old.feature_shape == (18, 4) and float(old.get("s", "a")[0, 0]) == 1.0
    stale = stale_temporaries(root)
    assert len(stale) == 1 and stale[0].name.startswith(".store.partial-")
    write_pano_store(root, keys, [np.zeros((2, 18, 6), np.float32)], np.zeros((2, 18, 2)), "float32", {"w": "new"})
    assert PanoStore(root).meta["w"] == "new" and PanoStore(root).feature_shape == (18, 6)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store", "writer.py"]  # no temporary of either write
    assert not list(root.glob(".*"))


def test_store_replacement_without_an_atomic_exchange_and_a_failed_write(tmp_path, monkeypatch):
    root = tmp_path / "store"
    keys = [("s", "a")]
    angles = np.zeros((1, 18, 2))
    write_pano_store(root, keys, [np.ones((1, 18, 4))], angles, "float32", {"w": "old"})
    monkeypatch.setattr(folder_module, "exchange", lambda a, b: False)  # another kernel: rename aside, then in
    write_pano_store(root, keys, [np.ones((1, 18, 5))], angles, "float32", {"w": "new"})
    assert PanoStore(root).meta["w"] == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["store"]

    def failing():
        yield np.ones((1, 18, 7))
        raise ValueError("the detector failed")

    with pytest.raises(ValueError, match="the detector failed"):
        write_pano_store(root, keys, failing(), angles, "float32", {"w": "failed"})
    assert PanoStore(root).meta["w"] == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["store"]
    (root / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="holds files that are not a store's \\(notes.txt\\)"):
        write_pano_store(root, keys, [np.ones((1, 18, 4))], angles, "float32", {})
    assert (root / "notes.txt").read_text() == "mine"


# -- a store against the checkpoint ---------------------------------------------------------------------------------
def _expect_width_error(capsys, option: str = "--pano") -> str:
    err = _one_line(capsys)
    assert f"{option} " in err and "width 6" in err and "width 8" in err and "bsg extract-pano" in err, err
    return err


def test_navigate_and_show_nav_refuse_a_store_of_another_width(setup, tiny_world, tmp_path, capsys):
    _, stores, run = setup
    common = ["--ckpt", str(run / "best.pt"), "--data", str(tiny_world), "--dataset", "r2r", "--bev",
              str(stores["bev"]), "--pano", str(stores["pano6"])]
    assert bsg(["navigate", *common, "-o", str(tmp_path / "sub.json")]) == 2
    err = _expect_width_error(capsys)
    assert "pano)" in err  # the store the run was trained on, from its run.json
    assert bsg(["show-nav", *common, "--instr-id", "x", "-o", str(tmp_path / "show")]) == 2
    _expect_width_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_checkpoint_without_a_store_record_is_checked_by_its_widths(setup, tiny_world, tmp_path, capsys):
    _, stores, run = setup
    ckpt = torch.load(run / "best.pt", weights_only=False)
    assert ckpt["stores"]["pano"] == {"kind": "pano", "width": 8, "views": 18}
    assert ckpt["stores"]["bev"] == {"kind": "bev", "width": 8, "cells": 121, "grid": [11, 11]}
    del ckpt["stores"]  # as checkpoints written before the record
    torch.save(ckpt, tmp_path / "old.pt")
    args = ["navigate", "--ckpt", str(tmp_path / "old.pt"), "--data", str(tiny_world), "--dataset", "r2r", "--bev",
            str(stores["bev"]), "--pano", str(stores["pano6"]), "-o", str(tmp_path / "sub.json")]
    assert bsg(args) == 2
    _expect_width_error(capsys)
    assert not (tmp_path / "sub.json").exists()


def test_train_nav_resume_and_init_refuse_a_store_of_another_width(setup, tiny_world, tmp_path, capsys):
    _, stores, run = setup
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    before = {p.name: p.stat().st_mtime_ns for p in copy.iterdir()}
    base = ["train-nav", "--dataset", "r2r", "--data", str(tiny_world), "--bev", str(stores["bev"]), "--pano",
            str(stores["pano6"]), "--no-progress"]
    assert bsg([*base, "--out", str(copy), "--resume", "--set", "train.max_steps=4"]) == 2
    assert "--resume" in _expect_width_error(capsys)
    assert {p.name: p.stat().st_mtime_ns for p in copy.iterdir()} == before  # nothing written
    sets = [x for s in RUN_SETTINGS for x in ("--set", s)]
    init = ["--config", "nav_demo", "--init", str(run / "best.pt"), *sets]
    assert bsg([*base, "--out", str(tmp_path / "new"), *init]) == 2
    assert "--init" in _expect_width_error(capsys)
    assert not (tmp_path / "new").exists()


def test_ablate_checks_restored_runs_against_the_stores_before_any_work(setup, tmp_path):
    from bsg.experiments.runs import NavRun, check_restored_runs
    from bsg.navigator.config import load_config

    _, stores, run = setup
    (tmp_path / "runs" / "k").mkdir(parents=True)
    shutil.copy(run / "last.pt", tmp_path / "runs" / "k" / "last.pt")
    cfg = load_config(None, TINY_NAVIGATOR)
    good = {"k": NavRun("k", cfg, {"bev": str(stores["bev"]), "pano": str(stores["pano"])}, {}, None)}
    check_restored_runs(good, {}, tmp_path)
    bad = {"k": NavRun("k", cfg, {"bev": str(stores["bev"]), "pano": str(stores["pano6"])}, {}, None)}
    with pytest.raises(InputError, match="--pano .*width 6, but the run runs/k was trained on a store with width 8"):
        check_restored_runs(bad, {}, tmp_path)


def test_a_duet_file_of_another_width_is_refused(setup, tiny_world, tmp_path, capsys):
    h5py = pytest.importorskip("h5py")
    world, stores, run = setup
    with h5py.File(tmp_path / "duet.h5", "w") as f:
        for scan, vp in FakePano(world).keys():
            f[f"{scan}_{vp}"] = np.zeros((36, 6), np.float32)
    args = ["navigate", "--ckpt", str(run / "best.pt"), "--data", str(tiny_world), "--dataset", "r2r", "--bev",
            str(stores["bev"]), "--pano", str(tmp_path / "duet.h5"), "-o", str(tmp_path / "sub.json")]
    assert bsg(args) == 2
    err = _expect_width_error(capsys)
    assert "duet.h5" in err


# -- REVERIE without objects, an empty instruction file, a failed run ---------------------------------------------
def test_reverie_without_an_object_store_navigates_and_scores_rgs_0(setup, tiny_world, tmp_path, capsys):
    _, stores, _ = setup
    run = tmp_path / "reverie"
    args = ["train-nav", "--dataset", "reverie", "--data", str(tiny_world), "--bev", str(stores["bev"]), "--pano",
            str(stores["pano"]), "--out", str(run), "--config", "nav_demo", "--no-progress"]
    assert bsg(args + [x for s in RUN_SETTINGS for x in ("--set", s)]) == 0  # its validation scores itself
    assert "navigation only, predObjId -1" in capsys.readouterr().out
    sub = tmp_path / "sub.json"
    assert bsg(["navigate", "--ckpt", str(run / "best.pt"), "--data", str(tiny_world), "--dataset", "reverie",
                "--bev", str(stores["bev"]), "--pano", str(stores["pano"]), "-o", str(sub)]) == 0
    entries = json.loads(sub.read_text())
    assert entries and all(e["predObjId"] == -1 for e in entries)
    metrics = tmp_path / "metrics.json"
    assert bsg(["eval-nav", "--data", str(tiny_world), "--dataset", "reverie", "--preds", str(sub), "--out",
                str(metrics)]) == 0
    scores = json.loads(metrics.read_text())
    summary = scores.get("summary", scores)
    assert summary["rgs"] == 0.0 and 0.0 <= summary["sr"] <= 1.0


def test_an_empty_instruction_file_is_an_error_naming_it(setup, tiny_world, tmp_path, capsys):
    _, stores, run = setup
    world = tmp_path / "world"
    shutil.copytree(tiny_world, world)
    (world / "tasks" / "R2R_val_unseen.json").write_text("[]")
    args = ["navigate", "--ckpt", str(run / "best.pt"), "--data", str(world), "--dataset", "r2r", "--bev",
            str(stores["bev"]), "--pano", str(stores["pano"]), "-o", str(tmp_path / "sub.json")]
    assert bsg(args) == 2
    err = _one_line(capsys)
    assert "R2R_val_unseen.json" in err and "at least one R2R instruction" in err
    assert not (tmp_path / "sub.json").exists()


def test_a_failed_run_leaves_no_stub_folder(setup, tiny_world, tmp_path, capsys):
    world, stores, _ = setup
    partial = write_pano(tmp_path / "partial", world, only=1)  # one viewpoint of the world
    base = ["train-nav", "--dataset", "r2r", "--data", str(tiny_world), "--bev", str(stores["bev"]), "--pano",
            str(partial), "--config", "nav_demo", "--no-progress", *[x for s in RUN_SETTINGS for x in ("--set", s)]]
    assert bsg([*base, "--out", str(tmp_path / "run")]) == 2
    assert "no panoramic features for scan/viewpoint" in _one_line(capsys)
    assert not (tmp_path / "run").exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("kept")
    assert bsg([*base, "--out", str(mine)]) == 2
    capsys.readouterr()
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]  # what it created is gone, the rest kept


def test_the_main_process_only_removes(tmp_path, monkeypatch):
    from bsg.runtime.run import removed_on_failure

    monkeypatch.setitem(os.environ, "RANK", "1")
    with pytest.raises(RuntimeError), removed_on_failure(tmp_path / "r"):
        (tmp_path / "r").mkdir()
        raise RuntimeError
    assert (tmp_path / "r").is_dir()


def test_pretrain_resume_refuses_a_store_of_another_width(setup, tiny_world, tmp_path, capsys):
    _, stores, _ = setup
    run = tmp_path / "pre"
    sets = [*TINY_NAVIGATOR, "train.max_steps=1", "train.batch_size=2", "train.eval_every=1", "train.ckpt_every=1",
            "data.val_episodes=2"]
    base = ["pretrain", "--dataset", "r2r", "--data", str(tiny_world), "--bev", str(stores["bev"]), "--out", str(run),
            "--no-progress"]
    assert bsg([*base, "--pano", str(stores["pano"]), "--config", "pretrain_demo",
                *[x for s in sets for x in ("--set", s)]]) == 0
    capsys.readouterr()
    assert bsg([*base, "--pano", str(stores["pano6"]), "--resume", "--set", "train.max_steps=2"]) == 2
    assert "--resume" in _expect_width_error(capsys)


def test_ablate_refuses_a_mixed_store_before_any_run(setup, tiny_world, tmp_path, capsys):
    _, stores, _ = setup
    mixed = tmp_path / "mixed"
    shutil.copytree(stores["pano"], mixed)
    meta = json.loads((mixed / "meta.json").read_text())
    (mixed / "meta.json").write_text(json.dumps({**meta, "shape": [meta["shape"][0], 18, 32]}))
    args = ["ablate", "--table", "bev-update", "--seeds", "1", "--dataset", "r2r", "--data", str(tiny_world),
            "--bev", str(stores["bev"]), "--pano", str(mixed), "--out", str(tmp_path / "out"),
            *[x for s in RUN_SETTINGS for x in ("--set", s)]]
    assert bsg(args) == 2
    assert "mixed/meta.json: field 'shape'" in _one_line(capsys)
    assert not (tmp_path / "out" / "runs").exists()
