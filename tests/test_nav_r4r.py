"""bsg make-r4r: the published joining rule on hand-made paths, the cap, and scoring on R4R."""

import pytest

from bsg.cli import main as bsg
from bsg.nav.baselines import run_baseline
from bsg.nav.evaluate import evaluate_file
from bsg.nav.r4r import make_r4r
from bsg.nav.submission import write_submission
from bsg.nav.toy import LINE_SCAN, write_line_world
from bsg.nav.world import NavWorld
from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import R2RItem, read_r2r, write_r2r


def _items():
    """On the 2 m line: A = v0 v1 v2, B = v3 v4, C = v5 v4."""
    return [
        R2RItem(10, LINE_SCAN, ["v0", "v1", "v2"], 0.5, ["a1 ", "a2 "], 4.0),
        R2RItem(11, LINE_SCAN, ["v3", "v4"], 1.5, ["b1"], 2.0),
        R2RItem(12, LINE_SCAN, ["v5", "v4"], 2.5, ["c1"], 2.0),
    ]


@pytest.fixture
def line(tmp_path):
    write_line_world(tmp_path)
    write_r2r(WorldPaths(tmp_path).task("R2R", "train"), _items())
    return tmp_path


def test_published_rule_by_hand(line):
    out = make_r4r(NavWorld(line), _items(), threshold=3.0)
    # end-to-start distances: A->B 2 m, B->C 2 m, C->B 2 m join; A->C 6 m and B->A, C->A 8 m do not;
    # B->B and C->C (2 m) would join a path to itself: excluded
    assert [(o.extra["first_path_id"], o.extra["second_path_id"]) for o in out] == [(10, 11), (11, 12), (12, 11)]
    ab, bc, cb = out
    assert ab.path == ["v0", "v1", "v2", "v3", "v4"] and ab.distance == 8.0
    assert bc.path == ["v3", "v4", "v5", "v4"] and bc.distance == 6.0
    assert cb.path == ["v5", "v4", "v3", "v4"] and cb.distance == 6.0
    assert [o.path_id for o in out] == [0, 1, 2]
    assert ab.instructions == ["a1 b1", "a2 b1"] and ab.heading == 0.5  # every a + b, the first heading
    assert ab.extra["shortest_path_distance"] == 8.0 and ab.extra["shortest_path"] == ["v0", "v1", "v2", "v3", "v4"]
    assert bc.extra["shortest_path"] == ["v3", "v4"] and bc.extra["shortest_path_distance"] == 2.0


def test_threshold_is_inclusive(line):
    assert len(make_r4r(NavWorld(line), _items(), threshold=2.0)) == 3
    assert make_r4r(NavWorld(line), _items(), threshold=1.9) == []


def test_cli_cap_and_determinism(line, capsys):
    args = ["make-r4r", "--data", str(line), "--splits", "train"]
    assert bsg(args) == 0
    dst = WorldPaths(line).task("R4R", "train")
    first = dst.read_bytes()
    assert bsg(args) == 0 and dst.read_bytes() == first
    assert [i.path_id for i in read_r2r(dst)] == [0, 1, 2]
    assert "3 R2R paths -> 3 R4R paths (4 instructions)" in capsys.readouterr().out
    assert bsg(args + ["--max-per-scan", "2", "--seed", "5"]) == 0
    capped = read_r2r(dst)
    assert len(capped) == 2 and capped[0].extra["first_path_id"] <= capped[1].extra["first_path_id"]


def test_scoring_r4r_oracle(line, tmp_path):
    assert bsg(["make-r4r", "--data", str(line), "--splits", "train"]) == 0
    write_submission(tmp_path / "p.json", run_baseline(line, "shortest", "r4r", "train"))
    summary, rows = evaluate_file(line, "r4r", "train", tmp_path / "p.json")
    assert summary["sr"] == 1.0 and summary["spl"] == 1.0
    # A+B is itself a shortest path (nDTW 1); B+C and C+B loop back, the oracle walks one edge (nDTW < 1)
    assert rows[0]["ndtw"] == 1.0 and rows[2]["ndtw"] < 1.0 and rows[3]["ndtw"] < 1.0


def test_test_split_is_refused(line, capsys):
    write_r2r(WorldPaths(line).task("R2R", "val_unseen"), [R2RItem(1, LINE_SCAN, ["v0"], 0.0, ["x"])])
    assert bsg(["make-r4r", "--data", str(line), "--splits", "val_unseen"]) == 2
    assert "needs full R2R paths" in capsys.readouterr().err


def test_the_teachers_tool_walks_r4r_paths_and_names_a_missing_task_file(line, tmp_path):
    """tools/r4r_teachers.py on the line world, whose joined paths turn back (v3 v4 v5 v4): without errors both
    reach the goal, and ``nearest`` cuts the turn that ``ordered`` walks; without R4R task files it is one error
    line."""
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parents[1] / "tools" / "r4r_teachers.py"
    cmd = [sys.executable, str(tool), "--data", str(line), "--split", "train", "--errors", "0", "0.5"]
    missing = subprocess.run(cmd, capture_output=True, text=True)
    assert missing.returncode == 2 and "R4R" in missing.stderr and missing.stderr.count("\n") == 1, missing.stderr
    assert bsg(["make-r4r", "--data", str(line), "--splits", "train"]) == 0
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = {r.split(" | ")[1]: [float(x) for x in r.strip(" |").split(" | ")[2:]] for r in done.stdout.splitlines()
            if r.startswith("| 0 %")}  # fmt: skip
    assert set(rows) == {"nearest", "ordered"} and rows["nearest"][2] == rows["ordered"][2] == 100.0  # SR
    assert rows["nearest"][1] < rows["ordered"][1]  # TL: the shortcut
    assert rows["nearest"][3] <= rows["ordered"][3] and rows["ordered"][4] == 0.0  # actions; the stop came first
    assert "| 50 % | ordered |" in done.stdout
