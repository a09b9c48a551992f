"""``tools/*.py`` run from any shell: a Python without the package re-runs them with the repository's venv."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BASE_PYTHON = Path(sys.base_prefix) / "bin" / "python3"


@pytest.mark.skipif(not BASE_PYTHON.is_file() or sys.prefix == sys.base_prefix, reason="needs a venv over a base")
@pytest.mark.parametrize("tool", ["jitter_predictions.py", "det_learning_curve.py", "nav_curves.py", "r4r_teachers.py"])
def test_tool_runs_from_a_python_without_the_package(tool, tmp_path):
    env = {"PATH": "/usr/bin:/bin", "VENV": str(Path(sys.prefix))}
    plain = subprocess.run([BASE_PYTHON, "-c", "import m3d2"], cwd=tmp_path, env=env, capture_output=True)
    assert plain.returncode != 0  # the base interpreter really lacks the package
    done = subprocess.run([BASE_PYTHON, REPO / "tools" / tool, "--help"], cwd=tmp_path, env=env,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"usage: {tool}")
