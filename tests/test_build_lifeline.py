"""A killed ``m3d2 build`` takes its workers with it, a second writer is refused, stale temporaries are swept."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from build_fixtures import build, config_for

from m3d2.builder.config import RunOptions
from m3d2.builder.runner import run_build
from m3d2.errors import InputError
from m3d2.shards.validate import validate_build

TESTS = Path(__file__).resolve().parent

HANGING_BUILD = """
import sys
sys.path.insert(0, sys.argv[1])
import m3d2.builder.runner as runner
from build_fixtures import config_for, run_scan_and_hang
from m3d2.builder.config import RunOptions
runner.run_scan = run_scan_and_hang
runner.run_build(config_for(sys.argv[2]), RunOptions(out=sys.argv[3], workers=2, progress=False))
"""


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as dead)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def wait_for(condition, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killed_build_takes_its_workers_and_a_rerun_sweeps_and_finishes(build_world, built, tmp_path):
    out = tmp_path / "out"
    main = subprocess.Popen([sys.executable, "-c", HANGING_BUILD, str(TESTS), str(build_world), str(out)])
    try:
        pids_dir = tmp_path / "pids"
        assert wait_for(lambda: len(list(pids_dir.glob("*"))) == 2, 60), "two workers start a scan each"
        workers = [int(p.read_text()) for p in pids_dir.iterdir()]
        assert all(alive(pid) for pid in workers)
        with pytest.raises(InputError, match="another 'm3d2 build' is writing into this folder"):
            build(build_world, out)
        main.send_signal(signal.SIGKILL)
        main.wait()
        assert wait_for(lambda: not any(alive(pid) for pid in workers), 10), "the workers die with the build"
    finally:
        if main.poll() is None:
            main.kill()
            main.wait()
    left = sorted(p.name for p in (out / "mcap").glob(".*.tmp"))
    assert len(left) == 2  # what the killed workers were writing
    result = run_build(config_for(build_world), RunOptions(out=str(out), workers=1, progress=False))
    assert result["complete"] and result["run"]["swept"] == 2
    assert not list(out.rglob("*.tmp"))
    assert validate_build(out) == []
    for p in built.rglob("*"):
        if p.is_file():
            assert (out / p.relative_to(built)).read_bytes() == p.read_bytes(), p


def test_validate_reports_stale_temporaries(built, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(built, out)
    split = sorted((out / "boxes").glob("split=*"))[0]
    stale = [out / "mcap" / ".abc.mcap.x1y2.tmp", split / ".abc.parquet.q9.tmp", out / ".manifest.json.z.tmp"]
    for path in stale:
        path.write_bytes(b"")
    lines = validate_build(out)
    assert len(lines) == 3 and all("stale temporary file (0 bytes)" in line for line in lines)
    assert sorted(line.split(":")[0] for line in lines) == sorted(map(str, stale))
    assert os.path.exists(stale[0])  # validate only reports
