"""bsg eval-nav: official semantics (start, jumps, missing ids), averaging, the JSON and the table."""

import json
import math
import re

import pytest

from bsg.cli import main as bsg
from bsg.nav.evaluate import evaluate_file, format_table
from bsg.nav.submission import write_submission
from bsg.nav.toy import write_line_world


@pytest.fixture
def line(tmp_path):
    write_line_world(tmp_path)
    return tmp_path


def _traj(*vps):
    return [[vp, 0.0, 0.0] for vp in vps]


def _write(tmp_path, entries, name="preds.json"):
    write_submission(tmp_path / name, entries)
    return tmp_path / name


def test_average_over_instructions(line):
    preds = _write(line, [{"instr_id": "0_0", "trajectory": _traj("v0", "v1", "v2", "v3", "v4")},
                          {"instr_id": "0_1", "trajectory": _traj("v0", "v1")}])
    summary, rows = evaluate_file(line, "r2r", "val_seen", preds)
    assert [r["instr_id"] for r in rows] == ["0_0", "0_1"]
    assert summary["sr"] == 0.5 and summary["spl"] == 0.375 and summary["tl"] == 5.0 and summary["ne"] == 3.0
    assert summary["ndtw"] == pytest.approx((math.exp(-2 / 12) + math.exp(-6 / 12)) / 2)
    assert set(summary) == {"ne", "sr", "osr", "spl", "tl", "ndtw", "sdtw", "cls"}


def test_turns_in_place_are_collapsed(line):
    preds = _write(line, [{"instr_id": i, "trajectory": _traj("v0", "v0", "v1", "v1", "v2", "v3", "v3")}
                          for i in ("0_0", "0_1")])
    summary, _ = evaluate_file(line, "r2r", "val_seen", preds)
    assert summary["ndtw"] == 1.0 and summary["spl"] == 1.0 and summary["cls"] == 1.0


def test_reverie_scores(line):
    preds = _write(line, [{"instr_id": "1_7_0", "trajectory": _traj("v0", "v1", "v2", "v3", "v4"), "predObjId": 7}])
    summary, _ = evaluate_file(line, "reverie", "val_seen", preds)
    assert summary["sr"] == 1.0 and summary["rgs"] == 1.0 and summary["rgspl"] == 0.75 and summary["spl"] == 0.75
    assert summary["ne"] == 2.0  # distance to the reference goal v3


@pytest.mark.parametrize(
    "entries,match",
    [
        ([{"instr_id": "0_0", "trajectory": _traj("v0")}], r"every instruction of R2R_val_seen.json \(1 of 2 missing, "
                                                           r"first 0_1\)"),
        ([{"instr_id": "0_0", "trajectory": _traj("v1", "v2")}, {"instr_id": "0_1", "trajectory": _traj("v0")}],
         r"trajectory \(instr_id 0_0\)'.*start at the start viewpoint v0, got 'v1'"),
        ([{"instr_id": "0_0", "trajectory": _traj("v0", "v2")}, {"instr_id": "0_1", "trajectory": _traj("v0")}],
         r"instr_id 0_0.*a jump from v0 to v2"),
        ([{"instr_id": "0_0", "trajectory": _traj("v0", "x9")}, {"instr_id": "0_1", "trajectory": _traj("v0")}],
         r"trajectory \(instr_id 0_0\)\[1\]'.*viewpoint of scan line0000000"),
        ([{"instr_id": "0_0", "trajectory": _traj("v0")}, {"instr_id": "0_0", "trajectory": _traj("v0")}],
         r"\[1\]\.instr_id'.*once"),
        ([{"instr_id": "5_0", "trajectory": _traj("v0")}], r"\[0\]\.instr_id'.*an instruction of R2R_val_seen"),
        ([{"instr_id": "0_0", "trajectory": [["v0", 0.0]]}], r"\[0\]\.trajectory \(instr_id 0_0\)\[0\]"),
    ],
)
def test_invalid_submissions_exit_2_with_a_clear_message(line, capsys, entries, match):
    preds = _write(line, entries)
    code = bsg(["eval-nav", "--dataset", "r2r", "--split", "val_seen", "--data", str(line), "--preds", str(preds)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and str(preds) in err
    assert re.search(match, err), err


def test_reverie_needs_pred_obj_id(line, capsys):
    preds = _write(line, [{"instr_id": "1_7_0", "trajectory": _traj("v0")}])
    assert bsg(["eval-nav", "--dataset", "reverie", "--split", "val_seen", "--data", str(line),
                "--preds", str(preds)]) == 2
    assert "predObjId" in capsys.readouterr().err


def test_cli_writes_json_and_table(line, capsys):
    preds = _write(line, [{"instr_id": i, "trajectory": _traj("v0", "v1", "v2", "v3")} for i in ("0_0", "0_1")])
    out, details = line / "m.json", line / "d.json"
    assert bsg(["eval-nav", "--dataset", "r2r", "--split", "val_seen", "--data", str(line), "--preds", str(preds),
                "--out", str(out), "--details", str(details)]) == 0
    text = capsys.readouterr().out
    assert "| r2r | 6.00 | 0.00 | 100.00 |" in text
    metrics = json.loads(out.read_text())
    assert metrics == {"ne": 0.0, "sr": 1.0, "osr": 1.0, "spl": 1.0, "tl": 6.0, "ndtw": 1.0, "sdtw": 1.0, "cls": 1.0}
    det = json.loads(details.read_text())
    assert det["config"]["margin_m"] == 3.0 and len(det["items"]) == 2


def test_format_table():
    table = format_table([("stop", {"ne": 6.0, "tl": 0.0, "sr": 0.0, "osr": 0.5, "spl": 0.0, "ndtw": 0.25,
                                    "sdtw": 0.0, "cls": 0.125})])
    assert table.splitlines()[0] == "| agent | TL (m) | NE (m) | SR | OSR | SPL | nDTW | SDTW | CLS |"
    assert table.splitlines()[2] == "| stop | 0.00 | 6.00 | 0.00 | 50.00 | 0.00 | 25.00 | 0.00 | 12.50 |"


def test_pred_obj_id_may_be_a_decimal_string(line):
    preds = _write(line, [{"instr_id": "1_7_0", "trajectory": _traj("v0", "v1", "v2", "v3"), "predObjId": "7"}])
    assert evaluate_file(line, "reverie", "val_seen", preds)[0]["rgs"] == 1.0


def _episode(instr_id, scan="s"):
    from bsg.nav.data import Episode

    return Episode(instr_id, scan, ("a", "b"), 0.0, "go", None, True)


def test_walk_agreement_counts_paths_whose_instructions_are_walked_alike():
    from bsg.nav.evaluate import walk_agreement
    from bsg.nav.submission import Prediction

    def pred(instr_id, *vps):
        return Prediction(instr_id, tuple((v, 0.0, 0.0) for v in vps))

    episodes = [_episode(i) for i in ("1_0", "1_1", "1_2", "2_0", "2_1", "3_0", "4_9_0", "4_9_1")]
    episodes.append(_episode("1_0", scan="t"))  # another scan's path 1: a path of its own, with one instruction
    preds = [
        pred("1_0", "a", "b", "c"), pred("1_1", "a", "a", "b", "b", "c"), pred("1_2", "a", "b", "c"),  # alike
        pred("2_0", "a", "b", "c"), pred("2_1", "a", "b", "d"),  # same first move, other walk
        pred("3_0", "a", "x"),  # one instruction: not counted
        pred("4_9_0", "a"), pred("4_9_1", "a", "b"),  # REVERIE-style ids: one stops, one moves
    ]
    got = walk_agreement(episodes, preds)
    assert got == {"paths": 3, "same_walk": pytest.approx(1 / 3), "same_first_move": pytest.approx(2 / 3)}


def test_cli_agreement_prints_and_records_it_beside_the_official_metrics(line, capsys):
    preds = _write(line, [{"instr_id": "0_0", "trajectory": _traj("v0", "v1", "v2", "v3")},
                          {"instr_id": "0_1", "trajectory": _traj("v0", "v1", "v0")}])
    out, details = line / "m.json", line / "d.json"
    assert bsg(["eval-nav", "--dataset", "r2r", "--split", "val_seen", "--data", str(line), "--preds", str(preds),
                "--out", str(out), "--details", str(details), "--agreement"]) == 0
    assert "paths with 2+ instructions: 1; walked alike: 0.0 %, same first move: 100.0 %" in capsys.readouterr().out
    assert "agreement" not in json.loads(out.read_text())
    assert json.loads(details.read_text())["agreement"] == {"paths": 1, "same_walk": 0.0, "same_first_move": 1.0}
