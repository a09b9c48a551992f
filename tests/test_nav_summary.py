"""The headline table of navigator tables (bsg.experiments.summary, tools/nav_summary.py): rows of several tables
on every scored split, the forward ratio, the margin against the pooled std, one-line errors for wrong inputs."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bsg.experiments.summary import collect, markdown, pooled_std
from m3d2.errors import InputError

TOOL = Path(__file__).resolve().parents[1] / "tools" / "nav_summary.py"


def _table(path: Path, split: str, rows: dict[str, list[float]]) -> Path:
    """A <table>.json whose rows have these per-seed SRs (SPL half of them), 3000 steps, selected at 2000 + seed."""
    result = {"table": "components", "split": split, "metrics": ["sr", "spl"], "rows": [
        {"name": name, "seeds": list(range(len(srs))), "per_seed": [
            {"seed": i, "steps": 3000, "best_step": 2000 + i, "metrics": {"sr": sr, "spl": sr / 2}}
            for i, sr in enumerate(srs)]} for name, srs in rows.items()]}  # fmt: skip
    path.write_text(json.dumps(result))
    return path


def test_pooled_std_is_the_sample_std_of_both_groups_about_their_means():
    a, b = [0.30, 0.32, 0.28], [0.20, 0.26]
    ss = sum((x - np.mean(a)) ** 2 for x in a) + sum((x - np.mean(b)) ** 2 for x in b)
    assert pooled_std(a, b) == pytest.approx(math.sqrt(ss / 3))
    assert pooled_std(a, a) == pytest.approx(np.std(a, ddof=1))
    assert math.isnan(pooled_std([0.3], [0.2]))


def test_rows_of_two_tables_on_both_splits_against_forward(tmp_path):
    val = _table(tmp_path / "components.json", "val_unseen", {"full model": [0.30, 0.32, 0.34], "basic agent":
                 [0.25, 0.27, 0.26]})  # fmt: skip
    _table(tmp_path / "components-test.json", "test", {"full model": [0.31, 0.29, 0.30], "basic agent":
           [0.30, 0.28, 0.32]})  # fmt: skip
    (tmp_path / "gt").mkdir()
    gt = _table(tmp_path / "gt" / "components.json", "val_unseen", {"full model": [0.40, 0.44]})
    entries, metrics, splits = collect([str(val), f"{gt}=gt-bev"])
    assert [e["name"] for e in entries] == ["full model", "basic agent", "gt-bev: full model"]
    assert metrics == ["sr", "spl"] and splits == ["val_unseen", "test"]
    assert entries[0]["steps"] == [[3000, 2000], [3000, 2001], [3000, 2002]] and "test" not in entries[2]["splits"]
    text = markdown(entries, metrics, splits, {"val_unseen": {"sr": 0.16}, "test": {"sr": 0.15}},
                    ("full model", "basic agent"))  # fmt: skip
    lines = text.splitlines()
    assert lines[2] == ("| full model | 3 | 3000 (2000), 3000 (2001), 3000 (2002) | 32.00 ± 2.00 | 16.00 ± 1.00 | "
                        "2.00x | 30.00 ± 1.00 | 15.00 ± 0.50 | 2.00x |")  # fmt: skip
    assert lines[4].startswith("| gt-bev: full model | 2 |") and lines[4].endswith("| 2.62x | — | — | — |")
    assert "- forward baseline: val_unseen SR 16.00, test SR 15.00" in lines
    assert "- full model minus basic agent, val_unseen SR: +6.00 (pooled std 1.58): larger than the pooled std" in lines
    assert "- full model minus basic agent, test SR: +0.00 (pooled std 1.58): within the pooled std" in lines
    with pytest.raises(InputError, match="--pair: no row 'nope'"):
        markdown(entries, metrics, splits, pair=("full model", "nope"))
    with pytest.raises(InputError, match="--rows x: in none of the tables"):
        collect([str(val)], ("x",))


def test_the_tool_writes_the_table_and_names_a_wrong_input(tmp_path):
    val = _table(tmp_path / "t.json", "val_unseen", {"full model": [0.3, 0.32], "basic agent": [0.2, 0.24]})
    (tmp_path / "fwd.json").write_text(json.dumps({"summary": {"sr": 0.15, "spl": 0.14}}))
    out = tmp_path / "summary.md"
    done = subprocess.run([sys.executable, TOOL, str(val), "--forward", f"val_unseen={tmp_path / 'fwd.json'}",
                           "--pair", "full model", "basic agent", "-o", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert out.read_text() == done.stdout and "| 2.07x |" in done.stdout
    (tmp_path / "bad.json").write_text("{")
    for args, expected in ((["bad.json"], "bad.json: not a readable table JSON"),
                           (["t.json", "--forward", "fwd.json"], "--forward fwd.json: expected SPLIT=METRICS.json"),
                           (["t.json", "--forward", "test=t.json"], "t.json: no 'sr' (expected bsg eval-nav"),
                           (["t.json", "--ratio", "ndtw"], "--ratio ndtw: not a metric of the tables (choose from sr"),
                           (["t.json", "--pair", "full model", "x"], "--pair: no row 'x'")):  # fmt: skip
        done = subprocess.run([sys.executable, TOOL, *args, "-o", "x.md"], cwd=tmp_path, capture_output=True,
                              text=True)  # fmt: skip
        assert done.returncode == 2 and expected in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "x.md").exists()
