"""The build's process pool leaves nothing behind: a killed build takes the fork server, the workers and the
resource tracker with it, and the pool stops within seconds however the build ends (dead worker, exception)."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from build_fixtures import config_for

import m3d2.builder.runner as runner
from m3d2.builder.config import RunOptions
from m3d2.builder.runner import run_build

TESTS = Path(__file__).resolve().parent
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the kernel's parent-death signal")

BUILD_HOLDING_THE_GIL = """
import sys
sys.path.insert(0, sys.argv[1])
import m3d2.builder.runner as runner
from m3d2.cli import main
from test_build_pool_shutdown import run_scan_holding_the_gil
runner.run_scan = run_scan_holding_the_gil
main(["build", "--scans", sys.argv[2] + "/v1/scans", "--out", sys.argv[3], "--workers", "2", "--quiet"])
"""


def _pids_dir(task) -> Path:
    return Path(task.out).parent / "pids"


def _publish_pid(task) -> None:
    """Write this worker's pid to ``<out>/../pids/<scan>``."""
    _pids_dir(task).mkdir(exist_ok=True)
    (_pids_dir(task) / task.scan).write_text(str(os.getpid()))


def run_scan_holding_the_gil(task):
    """A worker that publishes its pid, then blocks for a minute in C code that holds the GIL (libc ``sleep``
    through ``ctypes.PyDLL``): none of its Python threads can run, only the kernel can end it."""
    _publish_pid(task)
    ctypes.PyDLL(None).sleep(60)


def _stubborn(task):
    """A worker that ignores SIGTERM, publishes its pid, then sleeps for a minute: only SIGKILL ends it early."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _publish_pid(task)
    time.sleep(60)


def _wait_for_a_stubborn_worker(task) -> None:
    end = time.monotonic() + 60
    while not any(_pids_dir(task).glob("*")) and time.monotonic() < end:
        time.sleep(0.05)


def run_scan_dies_beside_a_stubborn_worker(task):
    """val_unseen: once the other worker is stubborn, writes the time (``time.monotonic``, one clock for all
    processes) to ``<out>/../died`` and exits abruptly, which breaks the pool; any other scan: stubborn."""
    if task.split != "val_unseen":
        return _stubborn(task)
    _wait_for_a_stubborn_worker(task)
    (Path(task.out).parent / "died").write_text(repr(time.monotonic()))
    os._exit(3)


def run_scan_returns_beside_a_stubborn_worker(task):
    """val_unseen: a failed entry once the other worker is stubborn (the build goes on); other scans: stubborn."""
    if task.split != "val_unseen":
        return _stubborn(task)
    _wait_for_a_stubborn_worker(task)
    return task.scan, {"status": "failed", "split": task.split, "reason": "stub"}, False


def running(process: psutil.Process | int) -> bool:
    """Whether ``process`` (or the process of that pid) runs; a zombie, dead but not yet reaped, counts as dead."""
    try:
        process = process if isinstance(process, psutil.Process) else psutil.Process(process)
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def wait_for(condition, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def two_scans(world: Path) -> tuple[str, ...]:
    """The val_unseen scan and one other of the world (one task per worker of a 2-worker pool)."""
    lines = {p.stem: p.read_text().split() for p in (Path(world) / "splits").glob("*.txt")}
    return lines["val_unseen"][0], lines["train"][0]


def published_pids(out: Path) -> list[int]:
    return [int(p.read_text()) for p in (out.parent / "pids").glob("*")]


def kill_all(pids: list[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.timeout(120)
def test_a_killed_build_leaves_no_process(build_world, tmp_path):
    out = tmp_path / "out"
    build = subprocess.Popen([sys.executable, "-c", BUILD_HOLDING_THE_GIL, str(TESTS), str(build_world), str(out)],
                             start_new_session=True)
    descendants = []
    try:
        assert wait_for(lambda: len(published_pids(out)) == 2, 60), "two workers start a scan each"
        descendants = psutil.Process(build.pid).children(recursive=True)
        kinds = sorted("tracker" if "resource_tracker" in " ".join(d.cmdline()) else
                       "server" if d.ppid() == build.pid else "worker" for d in descendants)
        assert kinds == ["server", "tracker", "worker", "worker"]
        assert set(published_pids(out)) <= {d.pid for d in descendants}
        build.send_signal(signal.SIGKILL)  # the main process only, not its process group
        build.wait()
        assert wait_for(lambda: not any(running(d) for d in descendants), 10), \
            [d.cmdline() for d in descendants if running(d)]
    finally:
        kill_all([build.pid, *(d.pid for d in descendants if running(d))])
        build.wait()


@pytest.mark.timeout(90)
def test_a_broken_pool_stops_in_seconds_even_with_a_worker_deaf_to_sigterm(build_world, tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "run_scan", run_scan_dies_beside_a_stubborn_worker)
    out = tmp_path / "out"
    try:
        result = run_build(config_for(build_world), RunOptions(out=str(out), scan_ids=two_scans(build_world),
                                                                workers=2, progress=False))
        took = time.monotonic() - float((tmp_path / "died").read_text())
        stubborn = published_pids(out)
        assert len(stubborn) == 1 and not running(stubborn[0])
    finally:
        kill_all(published_pids(out))
    reasons = [e["reason"] for e in result["scans"].values()]
    assert len(reasons) == 2 and all("worker process died: BrokenProcessPool" in r for r in reasons)
    assert took < 15, f"the build returned {took:.1f} s after its pool broke"  # the stubborn scan: 60 s


@pytest.mark.timeout(90)
def test_an_exception_in_the_build_stops_its_pool_in_seconds(build_world, tmp_path, monkeypatch):
    failed_at = []

    def fail(*args, **kwargs):
        failed_at.append(time.monotonic())
        raise RuntimeError("no space left on device")

    monkeypatch.setattr(runner, "run_scan", run_scan_returns_beside_a_stubborn_worker)
    monkeypatch.setattr(runner, "write_manifest", fail)  # the first scan's result cannot be recorded
    out = tmp_path / "out"
    try:
        with pytest.raises(RuntimeError, match="no space left"):
            run_build(config_for(build_world), RunOptions(out=str(out), scan_ids=two_scans(build_world), workers=2,
                                                          progress=False))
        took = time.monotonic() - failed_at[0]
        stubborn = published_pids(out)
        assert len(stubborn) == 1 and not running(stubborn[0])
    finally:
        kill_all(published_pids(out))
    assert took < 15, f"the build stopped {took:.1f} s after its error"  # the stubborn scan: 60 s
