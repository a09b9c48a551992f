"""bsg baseline: the oracle scores exactly 1, runs are deterministic and independent of batching."""

import json

import pytest

from bsg.cli import main as bsg
from bsg.nav.baselines import run_baseline
from bsg.nav.evaluate import evaluate_file
from bsg.nav.submission import read_submission, write_submission
from bsg.nav.toy import write_toy_world


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy")
    write_toy_world(root, n_scans=2, rows=4, cols=5, paths_per_split=5, seed=3)
    return root


@pytest.mark.parametrize("dataset", ["r2r", "reverie"])
def test_oracle_scores_exactly_one(toy, tmp_path, dataset):
    write_submission(tmp_path / "p.json", run_baseline(toy, "shortest", dataset, "val_unseen"))
    summary, _ = evaluate_file(toy, dataset, "val_unseen", tmp_path / "p.json")
    assert summary["sr"] == 1.0 and summary["spl"] == 1.0 and summary["ndtw"] == 1.0 and summary["ne"] == 0.0
    assert summary["cls"] == 1.0 and summary["sdtw"] == 1.0
    if dataset == "reverie":
        assert summary["rgs"] == 1.0 and summary["rgspl"] == 1.0


def test_stop_scores_the_floor(toy, tmp_path):
    write_submission(tmp_path / "p.json", run_baseline(toy, "stop", "r2r", "val_unseen"))
    summary, rows = evaluate_file(toy, "r2r", "val_unseen", tmp_path / "p.json")
    assert summary["tl"] == 0.0 and summary["spl"] == 0.0 and all(len(r) for r in rows)
    assert all(e["trajectory"] == e["trajectory"][:1] for e in json.loads((tmp_path / "p.json").read_text()))


@pytest.mark.parametrize("agent", ["random", "forward"])
def test_batching_does_not_change_results(toy, agent):
    one = run_baseline(toy, agent, "reverie", "val_seen", seed=4, batch_size=1)
    many = run_baseline(toy, agent, "reverie", "val_seen", seed=4, batch_size=64)
    assert one == many
    assert all(len(e["trajectory"]) <= 6 for e in one)  # 5 steps, then stop
    assert all("predObjId" in e for e in one)


def test_seed_changes_random_walks(toy):
    a = run_baseline(toy, "random", "r2r", "val_seen", seed=0)
    b = run_baseline(toy, "random", "r2r", "val_seen", seed=1)
    assert a != b


def test_cli_writes_a_valid_submission_deterministically(toy, tmp_path, capsys):
    args = ["baseline", "--agent", "random", "--dataset", "r2r", "--split", "test", "--data", str(toy), "--seed", "2"]
    assert bsg(args + ["-o", str(tmp_path / "a.json")]) == 0
    assert bsg(args + ["-o", str(tmp_path / "b.json")]) == 0
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    preds = read_submission(tmp_path / "a.json")
    assert len(preds) == 2 * 5 * 3 and all(len(p.trajectory) >= 1 for p in preds)
    assert bsg(["baseline", "--agent", "shortest", "--dataset", "r2r", "--split", "test", "--data", str(toy),
                "-o", str(tmp_path / "c.json")]) == 2
    assert "needs a goal" in capsys.readouterr().err


def test_pinned_random_baseline(toy, tmp_path):
    """Regression numbers of the seeded random walk on this toy world (change only with a reason, noted here)."""
    write_submission(tmp_path / "p.json", run_baseline(toy, "random", "r2r", "train", seed=0, steps=3))
    s, _ = evaluate_file(toy, "r2r", "train", tmp_path / "p.json")
    # first pinned with the initial implementation (toy world seed 3, 30 instructions)
    pinned = {"ne": 7.26952609205254, "sr": 0.06666666666666667, "osr": 0.16666666666666666,
              "spl": 0.06238756241311724, "tl": 5.942542340216743, "ndtw": 0.38803121247415445,
              "sdtw": 0.05475159480427814, "cls": 0.4379320828619579}
    assert s == pytest.approx(pinned, rel=1e-12)


@pytest.mark.slow
def test_end_to_end_on_synth_world(tmp_path):
    """m3d2 synth -> make-r4r -> baselines -> eval-nav; the oracle scores exactly 1 on R2R and REVERIE."""
    from m3d2.cli import main as m3d2

    world = tmp_path / "world"
    assert m3d2(["synth", "--out", str(world), "--houses", "3", "--seed", "0", "--image-size", "64x48"]) == 0
    assert bsg(["make-r4r", "--data", str(world)]) == 0
    for dataset in ("r2r", "reverie", "r4r"):
        for agent in ("stop", "random", "forward", "shortest"):
            preds, out = tmp_path / f"{dataset}-{agent}.json", tmp_path / f"{dataset}-{agent}.metrics.json"
            assert bsg(["baseline", "--agent", agent, "--dataset", dataset, "--split", "val_unseen",
                        "--data", str(world), "-o", str(preds)]) == 0
            assert bsg(["eval-nav", "--dataset", dataset, "--split", "val_unseen", "--data", str(world),
                        "--preds", str(preds), "--out", str(out)]) == 0
            metrics = json.loads(out.read_text())
            if agent == "shortest":
                assert metrics["sr"] == metrics["spl"] == 1.0
                if dataset != "r4r":
                    assert metrics["ndtw"] == 1.0
