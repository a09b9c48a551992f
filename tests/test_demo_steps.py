"""``make demo`` continues after an interruption: tools/demo_steps.py and tools/demo.sh on stub commands."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("demo_steps", REPO / "tools" / "demo_steps.py")
demo_steps = importlib.util.module_from_spec(spec)
spec.loader.exec_module(demo_steps)


def test_steps_key_and_train_mode(tmp_path):
    demo = tmp_path / "demo"
    assert demo_steps.check_key(demo, "houses=10 seed=0 ") is None
    assert demo_steps.check_key(demo, "houses=10  seed=0") is None  # same parameters
    assert "make clean" in demo_steps.check_key(demo, "houses=3 seed=0")
    assert not demo_steps.is_done(demo, "world")
    demo_steps.mark(demo, "world")
    assert demo_steps.is_done(demo, "world") and not demo_steps.is_done(demo, "build")

    run = demo / "det"
    assert demo_steps.train_mode(demo, "det", run) == "fresh"
    run.mkdir()
    (run / "log.jsonl").write_text("{}\n")  # killed before its first checkpoint
    assert demo_steps.train_mode(demo, "det", run) == "fresh"
    assert not run.exists() and (demo / "det.partial" / "log.jsonl").is_file()
    run.mkdir()
    (run / "last.pt").write_bytes(b"")
    assert demo_steps.train_mode(demo, "det", run) == "resume"
    demo_steps.mark(demo, "det")
    assert demo_steps.train_mode(demo, "det", run) == "done"
    assert demo_steps.main(["done", str(demo), "det"]) == 0 and demo_steps.main(["done", str(demo), "nav"]) == 1
    assert demo_steps.main(["check", str(demo), "houses=3"]) == 2


STUB = """#!/bin/sh
echo "$(basename "$0") $*" >> "$CALLS"
if [ "$(basename "$0")" = bsg ] && [ "$1" = train-det ]; then
    out=$(echo "$*" | sed 's/.*--out \\([^ ]*\\).*/\\1/')
    mkdir -p "$out" && : > "$out/last.pt"
    [ -n "$KILL_TRAINING" ] && exit 137
fi
exit 0
"""
PYTHON_STUB = """#!/bin/sh
[ "$1" = tools/demo_steps.py ] && exec {python} "$@"
echo "python $*" >> "$CALLS"
echo "scanA vpB"
"""


def run_demo(tmp_path, calls, **env):
    calls.write_text("")
    full = {**os.environ, "VENV": str(tmp_path / "venv"), "DEMO": str(tmp_path / "demo"), "CALLS": str(calls), **env}
    done = subprocess.run(["bash", str(REPO / "tools" / "demo.sh")], env=full, capture_output=True, text=True)
    return done, [line.split()[:2] for line in calls.read_text().splitlines()]


@pytest.mark.skipif(sys.platform == "win32", reason="bash script")
def test_demo_rerun_skips_complete_steps_and_resumes_training(tmp_path):
    bin_dir = tmp_path / "venv" / "bin"
    bin_dir.mkdir(parents=True)
    for name, text in (("m3d2", STUB), ("bsg", STUB), ("python", PYTHON_STUB.format(python=sys.executable))):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    calls = tmp_path / "calls.txt"

    first, log = run_demo(tmp_path, calls, KILL_TRAINING="1")  # killed during training
    assert first.returncode == 137
    assert log[:2] == [["m3d2", "synth"], ["m3d2", "check"]] and log[-1] == ["bsg", "train-det"]
    assert ["m3d2", "stats"] not in log  # the build prints the statistics table; no second copy

    second, log = run_demo(tmp_path, calls)
    assert second.returncode == 0, second.stderr
    assert "complete, skipped" in second.stdout
    assert ["m3d2", "synth"] not in log and ["m3d2", "build"] not in log and ["m3d2", "eval"] not in log[:2]
    train = [line for line in calls.read_text().splitlines() if "train-det" in line]
    assert len(train) == 1 and "--resume" in train[0] and "--config" not in train[0]
    lines = calls.read_text().splitlines()
    datasets = {line.split("--dataset ")[1].split()[0] for line in lines if " baseline " in line}
    assert datasets == {"r2r", "reverie", "r4r"}

    third, log = run_demo(tmp_path, calls)
    assert third.returncode == 0 and all(cmd == "python" for cmd, _ in log)  # everything complete

    other, _ = run_demo(tmp_path, calls, HOUSES="3")
    assert other.returncode == 2 and "make clean" in other.stderr
