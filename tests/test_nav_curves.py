"""Learning curves of navigator tables (bsg.experiments.report.plot_curves, tools/nav_curves.py): per row the mean
over seeds against training episodes, several tables on one figure, one-line errors for a wrong table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bsg.experiments.report import curve_series
from m3d2.errors import InputError

TOOL = Path(__file__).resolve().parents[1] / "tools" / "nav_curves.py"


def _table(path: Path, rows: dict[str, list[list[list[float]]]], batch: int = 8) -> Path:
    result = {"table": "components", "base_config": {"train": {"batch_size": batch}},
              "rows": [{"name": name, "per_seed": [{"seed": i, "curve": c} for i, c in enumerate(curves)]}
                       for name, curves in rows.items()]}  # fmt: skip
    path.write_text(json.dumps(result))
    return path


def test_series_carry_every_seed_and_the_episodes_per_step(tmp_path):
    full = [[[100, 0.2, 0.1], [200, 0.3, 0.2]], [[100, 0.25, 0.1], [200, 0.35, 0.3]]]
    result = json.loads(_table(tmp_path / "t.json", {"full model": full, "basic agent": full[:1]}).read_text())
    (series,) = curve_series(result, ("full model",), "gt-bev: ")
    assert series == {"name": "gt-bev: full model", "curves": full, "episodes_per_step": 8}
    result["rows"][1]["per_seed"][0].pop("curve")
    with pytest.raises(InputError, match="components 'basic agent': no learning curves"):
        curve_series(result)


def test_the_tool_draws_several_tables_on_one_figure_and_names_a_wrong_input(tmp_path):
    curve = [[100, 0.2, 0.1], [200, 0.3, 0.2], [300, 0.31, 0.25]]
    a = _table(tmp_path / "a.json", {"full model": [curve, curve[:2]], "basic agent": [curve]})
    b = _table(tmp_path / "b.json", {"full model": [curve]})
    out = tmp_path / "curves.png"
    done = subprocess.run([sys.executable, TOOL, str(a), f"{b}=gt-bev", "--rows", "full model", "-o", str(out)],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "(2 rows)" in done.stdout and out.read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "bad.json").write_text("{")
    for args, expected in ((["bad.json"], "bad.json: not a readable table JSON"),
                           (["a.json", "--rows", "nope"], "--rows nope: in none of the tables")):  # fmt: skip
        done = subprocess.run([sys.executable, TOOL, *args, "-o", "x.png"], cwd=tmp_path, capture_output=True,
                              text=True)  # fmt: skip
        assert done.returncode == 2 and expected in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "x.png").exists()
