"""Plan and run a build: choose the scans, resume from the manifest, run the per-scan tasks, write the manifest.

Executors run the same :func:`m3d2.builder.scan.run_scan` per scan: in this process (``workers == 1``), in a
process pool (``workers > 1``, one scan per task) or on Ray (``executor="ray"``: a cluster when
``RAY_ADDRESS`` is set, else a local Ray instance with ``workers`` CPUs; the scans and output folders must
be on a file system every Ray worker sees). The manifest is rewritten after every finished scan, so a killed
build resumes where it stopped.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.context as mp_context
import os
import shutil
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from tqdm import tqdm

from m3d2 import __version__
from m3d2.annotations import annotations_dir, load_scan_splits
from m3d2.builder.config import BuildConfig, RunOptions
from m3d2.builder.lifeline import bind_to_parent, build_lock, servers_die_with_me, stop_pool
from m3d2.builder.resume import remove_outputs
from m3d2.builder.task import ScanTask
from m3d2.errors import InputError
from m3d2.shards.manifest import read_manifest, write_manifest
from m3d2.shards.schema import ALL_TABLES, MANIFEST, MCAP_DIR, build_temporaries

RAY_HINT = "--executor ray needs Ray, which is not installed: pip install ray (or pip install 'bsg-m3d2[ray]')"


def select_scans(cfg: BuildConfig, scan_ids: tuple[str, ...] | None) -> list[tuple[str, str]]:
    """Sorted ``(scan, split)`` pairs to build: ``scan_ids`` or every scan folder of ``cfg.scans``. A scan that
    is missing or in no split is an InputError naming it."""
    splits = load_scan_splits(cfg.splits)
    source = cfg.splits or str(annotations_dir() / "splits")
    available = sorted(p.name for p in Path(cfg.scans).iterdir() if p.is_dir())
    if scan_ids:
        missing = sorted(set(scan_ids) - set(available))
        if missing:
            raise InputError(f"--scan-ids: scan {missing[0]} is not a folder of {cfg.scans}")
        chosen = sorted(set(scan_ids))
    else:
        chosen = available
    if not chosen:
        raise InputError(f"--scans {cfg.scans}: no scan folders")
    for scan in chosen:
        if scan not in splits:
            raise InputError(f"scan {scan} is in no split of {source} (list it in a <split>.txt of --splits, or "
                             "limit the build with --scan-ids)")
    return [(scan, splits[scan]) for scan in chosen]


def _config_difference(old: dict, new: dict) -> str:
    keys = sorted(set(old) | set(new))
    return "; ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in keys if old.get(k) != new.get(k))


def previous_entries(cfg: BuildConfig, run: RunOptions) -> dict[str, dict]:
    """The scan entries of an existing build in ``run.out`` to resume from ({} when there is none). With
    ``overwrite`` the old tables, MCAPs and manifest are deleted; a build made with another config or tool
    version is an InputError without it."""
    out = Path(run.out)
    if not (out / MANIFEST).exists():
        return {}
    if run.overwrite:
        for name in (*ALL_TABLES, MCAP_DIR):
            shutil.rmtree(out / name, ignore_errors=True)
        (out / MANIFEST).unlink()
        return {}
    data = read_manifest(out)
    if data.get("version") != __version__:
        raise InputError(f"{out} was built by m3d2 {data.get('version')}, this is {__version__}; pass --overwrite "
                         "to rebuild it, or choose another --out")
    # the manifest holds the folders relative to --out: compare them resolved, so a moved world + build resumes
    stored_config = BuildConfig.from_dict(data["config"]).resolved(out)
    if stored_config.with_depth != cfg.with_depth:
        made, rerun = ("with", "with") if stored_config.with_depth else ("without", "without")
        raise InputError(f"{out} holds a build made {made} --with-depth; rerun {rerun} --with-depth to resume it, "
                         "pass --overwrite to rebuild it, or choose another --out")
    stored = stored_config.to_dict()
    if stored != cfg.to_dict():
        diff = _config_difference(stored, cfg.to_dict())
        raise InputError(f"{out} holds a build made with another config ({diff}); pass --overwrite to replace "
                         "it, or choose another --out")
    return dict(data["scans"])


def _ray_results(tasks: list[ScanTask], workers: int) -> Iterator[tuple[str, dict, bool]]:
    try:
        import ray
    except ImportError as e:
        raise InputError(RAY_HINT) from e
    if not ray.is_initialized():
        kwargs = {} if os.environ.get("RAY_ADDRESS") else {"num_cpus": workers, "include_dashboard": False}
        ray.init(log_to_driver=False, **kwargs)
    remote = ray.remote(num_cpus=1)(run_scan)
    pending = {remote.remote(t): t for t in tasks}
    while pending:
        (ref,), _ = ray.wait(list(pending), num_returns=1)
        task = pending.pop(ref)
        try:
            yield ray.get(ref)
        except Exception as e:  # the worker died (run_scan itself turns data errors into failed entries)
            yield _worker_died(task, e)


def _worker_died(task: ScanTask, error: Exception) -> tuple[str, dict, bool]:
    remove_outputs(task.out, task.scan)
    reason = f"worker process died: {type(error).__name__}: {error}".splitlines()[0]
    return task.scan, {"status": "failed", "split": task.split, "reason": reason}, False


# What the pool's server imports once, before it forks the workers; lifeline first: it binds the server to this
# process (servers_die_with_me) before the long imports of the builder.
POOL_PRELOAD = ["m3d2.builder.lifeline", "m3d2.builder.scan"]


def run_scan(task: ScanTask) -> tuple[str, dict, bool]:
    """:func:`m3d2.builder.scan.run_scan`, imported on first use: a build with a pool never imports the builder's
    heavy modules (Open3D, ...) in this process, the pool's server does (see :func:`pool_context`)."""
    from m3d2.builder.scan import run_scan as run

    return run(task)


def _launch_without_main(popen, process_obj):
    """Start a spawn or forkserver child that does not import the parent's ``__main__``: such a child re-runs the
    parent's main script (or module) before its first task, and for a script such as a benchmark that costs more
    than a scan. The workers only run :func:`run_scan`, which needs nothing from ``__main__``, so its
    ``__file__`` and ``__spec__`` are hidden while the child's start data is taken."""
    main = sys.modules["__main__"]
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if k in main.__dict__}
    main.__dict__.pop("__file__", None)
    main.__spec__ = None
    try:
        return popen(process_obj)
    finally:
        main.__dict__.update(saved)


class _SpawnWorker(mp_context.SpawnProcess):
    @staticmethod
    def _Popen(process_obj):
        return _launch_without_main(mp_context.SpawnProcess._Popen, process_obj)


class _SpawnWorkerContext(mp_context.SpawnContext):
    Process = _SpawnWorker


if sys.platform != "win32":

    class _ForkServerWorker(mp_context.ForkServerProcess):
        @staticmethod
        def _Popen(process_obj):
            return _launch_without_main(mp_context.ForkServerProcess._Popen, process_obj)

    class _ForkServerWorkerContext(mp_context.ForkServerContext):
        Process = _ForkServerWorker


def pool_context() -> mp_context.BaseContext:
    """The multiprocessing context of the worker pool, its server started now (so that its imports run while this
    process plans the build; :func:`_start_server_away_from_cwd`). forkserver: workers fork from a clean server that
    imported the builder once (no inherited Open3D or BLAS threads, no per-worker import cost); spawn where there is
    none. Either way the workers skip the parent's ``__main__`` (:func:`_launch_without_main`)."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return _SpawnWorkerContext()
    ctx = _ForkServerWorkerContext()
    ctx.set_forkserver_preload(POOL_PRELOAD)
    _start_server_away_from_cwd()
    return ctx


def _start_server_away_from_cwd() -> None:
    """Start the fork server in the folder that holds the ``m3d2`` package. Python 3.11's server ignores the
    parent's ``sys.path`` and keeps ``''`` (its working directory) first, so a folder named ``m3d2`` where the
    command runs (``m3d2 build --out m3d2``) would be imported as the package by the server's preload, and every
    worker would die on its first task. The workers still run in the caller's directory: each one changes to it
    before its task (``multiprocessing.spawn.prepare``). The server dies with this process (servers_die_with_me)."""
    from multiprocessing import forkserver

    here = os.getcwd()
    os.chdir(Path(__file__).resolve().parents[2])
    try:
        with servers_die_with_me():
            forkserver.ensure_running()
    finally:
        os.chdir(here)


def execute(tasks: list[ScanTask], workers: int, executor: str) -> Iterator[tuple[str, dict, bool]]:
    """Yield ``run_scan`` results in completion order."""
    if executor == "ray":
        yield from _ray_results(tasks, workers)
    elif workers == 1 or len(tasks) == 1:
        for t in tasks:
            yield run_scan(t)
    else:
        yield from _pool_results(tasks, workers)


def _pool_results(tasks: list[ScanTask], workers: int) -> Iterator[tuple[str, dict, bool]]:
    """Run the tasks in a process pool. A dead worker breaks the pool: its scan and every scan not finished yet
    fail. However the iteration ends (done, broken pool, exception, closed early), the pool is gone within a few
    seconds (:func:`stop_pool`)."""
    # bind_to_parent: a killed build takes its workers with it (no writer left in --out)
    pool = ProcessPoolExecutor(min(workers, len(tasks)), mp_context=pool_context(), initializer=bind_to_parent,
                               initargs=(os.getpid(),))
    try:
        futures = {}
        for t in tasks:
            try:
                futures[pool.submit(run_scan, t)] = t
            except BrokenProcessPool as e:  # a worker died before every scan was handed out: fail the rest too
                yield _worker_died(t, e)
        for future in as_completed(futures):
            try:
                yield future.result()
            except Exception as e:  # a worker process died (killed, out of memory): fail its scan
                yield _worker_died(futures[future], e)
    finally:
        stop_pool(pool)


def run_build(cfg: BuildConfig, run: RunOptions) -> dict:
    """Build (or resume) ``run.out``. Returns the final manifest dict plus ``run`` counts of this invocation
    (``built``, ``reused``, ``failed`` scan lists, ``swept``: stale temporaries of a killed build removed).
    One build at a time writes into a folder (InputError for a second one, see m3d2.builder.lifeline)."""
    selected = select_scans(cfg, run.scan_ids)
    if run.executor == "local" and run.workers > 1 and len(selected) > 1:
        pool_context()  # the pool's imports overlap the resume checks below
    Path(run.out).mkdir(parents=True, exist_ok=True)
    with build_lock(run.out):
        # no other writer holds the folder, so every temporary in it is a leftover of a killed build
        swept = build_temporaries(run.out)
        for path in swept:
            path.unlink()
        entries = previous_entries(cfg, run)
        return _run_tasks(cfg, run, selected, entries, swept=len(swept))


def _run_tasks(cfg: BuildConfig, run: RunOptions, selected: list[tuple[str, str]], entries: dict[str, dict],
               swept: int) -> dict:
    in_process = run.executor == "local" and (run.workers == 1 or len(selected) == 1)
    tasks = [ScanTask(scan, split, run.out, cfg, entries.get(scan), progress=run.progress and in_process,
                      verify_images=run.verify_images) for scan, split in selected]
    stored_config = cfg.relative_to(run.out).to_dict()  # no absolute paths in the outputs
    done = {"built": [], "reused": [], "failed": []}
    bar = tqdm(total=len(tasks), desc="scans", unit="scan", disable=not run.progress)
    if swept:
        tqdm.write(f"removed {swept} temporary file(s) left in {run.out} by a killed build")
    # closing: an exception here stops the pool now, not when the generator is collected
    with contextlib.closing(execute(tasks, run.workers, run.executor)) as results:
        for scan, entry, reused in results:
            entries[scan] = entry
            write_manifest(run.out, stored_config, entries)
            kind = "failed" if entry["status"] != "ok" else "reused" if reused else "built"
            done[kind].append(scan)
            if kind == "failed":
                tqdm.write(f"scan {scan} failed: {entry['reason']}")
            bar.update(1)
            bar.set_postfix(built=len(done["built"]), reused=len(done["reused"]), failed=len(done["failed"]))
    bar.close()
    manifest = write_manifest(run.out, stored_config, entries)
    return {**manifest, "run": {**done, "swept": swept}}
