"""The demo's last screen (tools/demo_summary.py): baselines and trained models side by side, one verdict each."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _write(path: Path, value) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value))


def _demo(root: Path, nav_sr: float) -> Path:
    summary = {"split": "val_unseen", "n_gt": 473, "mAR@0.25": 0.1, "mAP@0.50": 0.0}
    _write(root / "eval_det" / "metrics_summary.json", {**summary, "mAP@0.25": 0.021})
    _write(root / "eval_prior" / "metrics_summary.json", {**summary, "mAP@0.25": 0.0})
    _write(root / "det" / "run.json", {"steps": 505, "train_minutes": 10.0})
    for agent, sr in (("random", 0.1167), ("forward", 0.30), ("bsg", nav_sr)):
        _write(root / "nav" / f"r2r_{agent}_metrics.json", {"sr": sr, "spl": sr / 2, "tl": 9.5})
    _write(root / "nav_r2r" / "run.json",
           {"steps": 300, "train_minutes": 7.1, "best": {"step": 250}, "val_instructions": 240})
    (root / "nav" / "show_nav").mkdir(parents=True)
    (root / "nav" / "show_nav" / "step_01.png").write_bytes(b"")
    return root


def _run(demo: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "tools" / "demo_summary.py"), str(demo)],
                          capture_output=True, text=True)


def test_side_by_side_table_and_verdicts(tmp_path):
    done = _run(_demo(tmp_path / "win", 0.4125))
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "the detector beats the no-image prior (2.10 vs 0.00 mAP@0.25)" in out
    assert "the navigator beats the forward baseline: 11.25 SR points above it (1.38x its SR)" in out
    rows = [line for line in out.splitlines() if line.startswith("  ") and "verdict" not in line]
    assert any(line.split()[-3:] == ["30.00", "15.00", "9.50"] for line in rows)  # forward: SR, SPL, TL
    assert any("300 steps" in line and "best.pt of step 250" in line for line in rows)
    assert "show_nav" in out
    saved = json.loads((tmp_path / "win" / "summary.json").read_text())
    assert saved["navigator"]["navigator_beats_forward"] and saved["navigator"]["forward_sr"] == 0.30

    lose = _run(_demo(tmp_path / "lose", 0.2625)).stdout
    assert "the navigator does NOT beat the forward baseline: 3.75 SR points below it (0.88x its SR)" in lose


def test_missing_outputs_say_which_file(tmp_path):
    demo = _demo(tmp_path / "demo", 0.4)
    (demo / "nav" / "r2r_bsg_metrics.json").unlink()
    done = _run(demo)
    assert done.returncode != 0 and len(done.stderr.strip().splitlines()) == 1
    assert "r2r_bsg_metrics.json is missing" in done.stderr
    (demo / "nav" / "r2r_bsg_metrics.json").write_text("{")
    done = _run(demo)
    assert done.returncode != 0 and "not JSON" in done.stderr and not (demo / "summary.json").exists()
