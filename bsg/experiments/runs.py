"""The runs of a table, each resumable: navigator and pretraining runs, the detector rows' stores, the job pool.

    DIR/runs/<key>/                   train-nav run folder (config.yaml, run.json, last.pt, best.pt, log.jsonl, ...)
    DIR/runs/<key>/ablate.json        what the key hashes: config, dataset, world and store digests, store paths
    DIR/runs/<key>/submission/<split>.json   ``bsg navigate`` with best.pt (last.pt when no validation improved)
    DIR/runs/<key>/eval/<split>.json  ``bsg eval-nav``'s mean metrics (fractions, metres)
    (``<split>-shuffled.json`` for both when the instructions are shuffled, the vision-only probe)
    DIR/det/untrained/<key>/bev_store the ``w/o detection`` store: an untrained detector's BEV encoder
    DIR/det/stores/<digest>/          ``bev-stores``: a given store's detector scored (predictions/, eval/)
    DIR/pretrain/<key>/               the pretraining table: a ``bsg pretrain`` run its pretrained row starts from

Every step is skipped when its output is complete: training when ``run.json`` says ``finished`` (resumed from
``last.pt`` when it is there and not finished), navigation when the submission exists, the evaluation when its JSON
exists (each written atomically, in this order). A run that differs from a finished one of the same folder only by
a larger ``train.max_steps`` (or by its plateau stop, ``train.until_flat``), under a constant rate after warm-up,
grows from it (:func:`shorter_run`): a copy of
that run resumed to the new step count, which gives exactly the log and weights of training it from the start;
its ``ablate.json`` names the run it grew from (``grown_from``). Records trained on another machine are taken over
by :mod:`bsg.experiments.adopt`. A run (and a pretraining) is completed under its lock, ``runs/<key>.lock``
(:func:`run_lock`): two processes completing tables on one folder train a run they share once.

The navigator runs in this process (``train``, ``navigate``, ``evaluate`` directly), or, with ``jobs > 1``, in a
pool of ``jobs`` processes, each run with ``train.threads=1``, or with ``executor="ray"`` as Ray tasks of one CPU each
(a cluster when ``RAY_ADDRESS`` is set, else a local Ray of ``jobs`` CPUs; Ray is imported only then)
(:func:`run_pending`).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import os
import shutil
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

import torch

try:
    import fcntl
except ImportError:  # not POSIX: no run locks
    fcntl = None

from bsg.det.config import to_dict as det_dict
from bsg.det.data import open_reader
from bsg.det.model import build_model
from bsg.experiments.det_table import run_key, score_checkpoint, shards_digest
from bsg.experiments.identity import RECORD_EXTRA, run_record
from bsg.experiments.plan import DET_METRICS
from bsg.nav.data import get_spec
from bsg.nav.evaluate import evaluate, load_submission, walk_agreement
from bsg.nav.submission import write_submission
from bsg.navigator.config import NavConfig
from bsg.navigator.engine import train as train_nav
from bsg.navigator.navigate import navigate
from bsg.navigator.pretrain import pretrain
from bsg.navigator.stores import match_checkpoint, open_stores
from bsg.runtime.checkpoint import load_checkpoint
from bsg.runtime.curve import NAV_CURVES, plot_learning_curve
from bsg.runtime.distributed import resolve_device
from bsg.runtime.run import provenance_path, update_json, write_json
from bsg.runtime.trainer import resume_free
from bsg.writers.bev import extract
from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic

EXECUTORS = ("local", "ray")  # where the pending navigator runs go: this machine's processes, or Ray tasks
RAY_HINT = "--executor ray needs Ray, which is not installed: pip install ray (or pip install 'bsg-m3d2[ray]')"


@dataclass
class NavSteps:
    """How many times each step ran (not skipped): navigator trainings, navigations, evaluations; detector steps
    (``bsg.experiments.det_table.Steps``) and untrained BEV stores."""

    trained: int = 0
    navigated: int = 0
    evaluated: int = 0
    det: object = None
    untrained: int = 0
    pretrained: int = 0

    def add(self, other: NavSteps) -> None:
        self.trained += other.trained
        self.navigated += other.navigated
        self.evaluated += other.evaluated


@dataclass(frozen=True)
class NavRun:
    """A planned navigator run: its key, config and the stores it reads (name -> path)."""

    key: str
    cfg: NavConfig
    stores: dict
    inputs: dict
    init: str | None = None  # the pretraining checkpoint it starts from (train-nav --init)
    world: str = ""  # the world's identity (world_identity), recorded in its ablate.json; set before it trains


def rel(path: Path, out: Path) -> str:
    """``path`` relative to the table folder ``out``, as the table and the messages name it."""
    return path.relative_to(out).as_posix()


def run_state(run: Path) -> str:
    """``finished`` | ``partial`` (a last.pt to resume) | ``missing``."""
    path = run / "run.json"
    if path.exists() and json.loads(path.read_text()).get("finished"):
        return "finished"
    return "partial" if (run / "last.pt").exists() else "missing"


def checkpoint_of(run: Path) -> Path:
    """best.pt (selected on the validation split), else last.pt."""
    return run / "best.pt" if (run / "best.pt").exists() else run / "last.pt"


def scored_name(split: str, instructions: str = "given") -> str:
    """The name of a run's submission and scores (and the suffix of a table's files) on ``split``: the split, with
    ``-shuffled`` when the episodes read shuffled instructions (:func:`bsg.nav.data.shuffle_instructions`)."""
    return split if instructions == "given" else f"{split}-{instructions}"


# -- shorter runs grow -----------------------------------------------------------------------------------------------
STOPS = ("max_steps", "until_flat")  # the train fields that say where a run ends, not what its steps compute


def _without_stops(inputs: dict) -> dict:
    config = {**inputs["config"], "train": {k: v for k, v in inputs["config"]["train"].items() if k not in STOPS}}
    return {**inputs, "config": config}


def _prefix_of(theirs: dict, run: dict, inputs: dict) -> bool:
    """Whether a finished run (its key ``theirs``, its ``run.json`` ``run``) is the first steps of the run of
    ``inputs``: stopped by its step count or its plateau at a step S before the other's ``max_steps``, at a
    validation and a log line the other makes too, and the other's plateau stop (``until_flat``: from that step on)
    would not have ended it sooner: off, from S on, or from no earlier than the shorter run's own (which held at
    every validation it checked before S)."""
    train, mine = theirs["config"]["train"], inputs["config"]["train"]
    steps = run.get("steps")
    if not run.get("finished") or run.get("stopped_by") not in ("max_steps", "flat") or not isinstance(steps, int):
        return False
    if steps >= mine["max_steps"] or steps % mine["eval_every"] or steps % mine["log_every"]:
        return False
    flat, their_flat = mine.get("until_flat", 0), train.get("until_flat", 0)
    return not flat or flat >= steps or (their_flat > 0 and flat >= their_flat)


def shorter_run(inputs: dict, runs: Path) -> Path | None:
    """The finished run under ``runs`` that the run of ``inputs`` continues, or None: the longest one whose inputs
    differ only by where it stops (``train.max_steps``, ``train.until_flat``) and whose steps are the first steps
    of that run (:func:`_prefix_of`), with a ``last.pt``, under a constant rate after warm-up (``optim.min_lr_ratio``
    1). Its steps are then the first steps of the longer run, exactly: the trainer resumes a run with a larger
    ``max_steps`` only under such a rate (:func:`bsg.runtime.trainer.resume_free`); one that reached its plateau
    and grows into a run of the same plateau stop ends where it did."""
    config = inputs["config"]
    if "train.max_steps" not in resume_free(config) or not runs.is_dir():
        return None
    same, best = _without_stops(inputs), None
    for record in sorted(runs.glob("*/ablate.json")):
        folder = record.parent
        info = json.loads(record.read_text())
        theirs = {k: v for k, v in info.items() if k not in RECORD_EXTRA}
        if set(theirs) != set(inputs) or not isinstance(theirs.get("config", {}).get("train"), dict):
            continue
        if _without_stops(theirs) != same or not (folder / "last.pt").exists():
            continue
        run = json.loads((folder / "run.json").read_text()) if (folder / "run.json").exists() else {}
        if _prefix_of(theirs, run, inputs) and (best is None or run["steps"] > best[0]):
            best = (run["steps"], folder)
    return best[1] if best else None


def grow_run(source: Path, run: Path) -> None:
    """Start ``run`` as a copy of the finished shorter run ``source`` (checkpoints, log, vocabulary; not its
    navigation or scores), marked unfinished so that it resumes from ``source``'s last step. What ``run`` held is
    replaced: it has no checkpoint (a run stopped before its first), so nothing of it could be resumed."""
    tmp = run.with_name(run.name + ".growing")
    for folder in (tmp, run):
        if folder.exists():
            shutil.rmtree(folder)
    shutil.copytree(source, tmp, ignore=shutil.ignore_patterns("eval", "submission", "ablate.json"))
    update_json(tmp / "run.json", finished=False)
    tmp.rename(run)


# -- one process per run ----------------------------------------------------------------------------------------------
def _lock_path(run: Path) -> Path:
    return run.with_name(run.name + ".lock")


@contextlib.contextmanager
def run_lock(run: Path, echo: Callable[[str], None] | None = None):
    """Hold ``<run>.lock`` beside the run folder (an exclusive ``flock``) while the run trains and is scored, so
    that two processes completing tables which share a run (two ablates on one folder) train it once: the second
    says so and waits, then finds it complete. The lock goes with the process, however it ends."""
    if fcntl is None:
        yield
        return
    path = _lock_path(run)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            (echo or print)(f"  {run.parent.name}/{run.name}: another process is completing it; waiting for it")
            fcntl.flock(f, fcntl.LOCK_EX)
        yield


def is_locked(run: Path) -> bool:
    """Whether another process holds the run's lock now (a probe: it may be taken or released just after)."""
    if fcntl is None or not _lock_path(run).exists():
        return False
    with open(_lock_path(run), "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f, fcntl.LOCK_UN)
        return False


# -- one navigator run -----------------------------------------------------------------------------------------------
def _learning_curve(run: Path) -> None:
    """The run's learning_curve.png, as train-nav writes it (drawn once, from log.jsonl)."""
    if (run / "log.jsonl").exists() and not (run / "learning_curve.png").exists():
        plot_learning_curve(run / "log.jsonl", run / "learning_curve.png", curves=NAV_CURVES)


def _unscorable(run: Path, split: str) -> InputError:
    """The error of a finished run that must navigate ``split`` but holds no checkpoint."""
    return InputError(
        f"{run}: finished but has no best.pt or last.pt (a record restored without checkpoints?), so {split} "
        "cannot be scored; remove the folder to retrain it"
    )


def _open(paths: dict[str, str]):
    return open_stores(paths.get("bev"), paths.get("pano"), paths.get("objects"))


def _train(spec: NavRun, data: str, dataset: str, run: Path, progress: bool) -> bool:
    """Train ``spec`` into ``run`` unless it is finished (resumed, or grown from a shorter finished run); whether it
    trained now."""
    state, grown = run_state(run), None
    if state == "missing":
        source = shorter_run(spec.inputs, run.parent)
        if source is not None:
            grow_run(source, run)
            state, grown = "partial", source.name
    if state == "finished":
        return False
    if grown is None and (run / "ablate.json").exists():  # a grown run interrupted: it still grew from there
        grown = json.loads((run / "ablate.json").read_text()).get("grown_from")
    run.mkdir(parents=True, exist_ok=True)
    record = run_record(spec.inputs, spec.stores, run, spec.world)
    write_json(run / "ablate.json", record | ({"grown_from": grown} if grown else {}))
    summary = train_nav(
        spec.cfg,
        data,
        dataset,
        _open(spec.stores),
        run,
        resume=state == "partial",
        init=spec.init,
        store_paths=spec.stores,
        progress=progress,
        echo=print if progress else lambda s: None,
    )
    if not summary.get("finished"):
        raise InputError(f"{run}: training stopped by {summary.get('stopped_by')}, not finished")
    return True


def _navigate(spec: NavRun, ckpt: Path, data: str, dataset: str, split: str, instructions: str, sub: Path) -> None:
    """Navigate ``split`` with the checkpoint ``ckpt`` into the submission ``sub``."""
    if not ckpt.exists():
        raise _unscorable(ckpt.parent, split)
    stores = _open(spec.stores)
    threads = torch.get_num_threads()
    try:
        device = resolve_device(spec.cfg.train.device, "train.device")
        entries = navigate(str(ckpt), data, dataset, split, stores, 16, device, instructions=instructions)
    finally:
        torch.set_num_threads(threads)
    write_submission(sub, entries)


def _score(sub: Path, ckpt: Path, data: str, dataset: str, split: str, instructions: str, scores: Path) -> dict:
    """Score the submission ``sub`` (``bsg eval-nav``) into ``scores``; its mean metrics."""
    world, episodes, predictions = load_submission(data, dataset, split, sub)
    task = get_spec(dataset)
    summary, rows = evaluate(
        world,
        episodes,
        predictions,
        objects=task.object_goal,
        source=sub,
        split_name=world.paths.task(task.file_prefix, split).name,
    )
    record = {
        "summary": summary,
        "agreement": walk_agreement(episodes, predictions),
        "instructions": len(rows),
        "checkpoint": ckpt.name,
        "split": split,
        "instruction_mode": instructions,
        "dataset": dataset,
    }
    write_text_atomic(scores, json.dumps(record, indent=2, sort_keys=True) + "\n")
    return summary


def complete_nav_run(
    spec: NavRun,
    data: str,
    dataset: str,
    out: str | os.PathLike,
    split: str = "val_unseen",
    progress: bool = False,
    instructions: str = "given",
    echo: Callable[[str], None] | None = None,
) -> tuple[dict, NavSteps]:
    """Train (or resume), navigate ``split`` and score it in ``out/runs/<key>``, skipping complete steps, under the
    run's lock (:func:`run_lock`); returns eval-nav's mean metrics and the step counts. ``instructions="shuffled"``:
    the navigation reads another path's instructions (the vision-only probe), scored under ``<split>-shuffled``."""
    run = Path(out) / "runs" / spec.key
    steps = NavSteps()
    name = scored_name(split, instructions)
    sub = run / "submission" / f"{name}.json"
    scores = run / "eval" / f"{name}.json"
    if scores.exists():
        _learning_curve(run)
        return json.loads(scores.read_text())["summary"], steps
    with run_lock(run, echo):
        if scores.exists():  # completed by the process that held the lock
            _learning_curve(run)
            return json.loads(scores.read_text())["summary"], steps
        steps.trained += _train(spec, data, dataset, run, progress)
        _learning_curve(run)
        ckpt = checkpoint_of(run)
        if not sub.exists():
            _navigate(spec, ckpt, data, dataset, split, instructions, sub)
            steps.navigated += 1
        summary = _score(sub, ckpt, data, dataset, split, instructions, scores)
    steps.evaluated += 1
    return summary, steps


def complete_pretrain_run(pre_cfg, data: str, dataset: str, stores: dict[str, str], folder: Path, inputs: dict,
                          world: str, progress: bool = False) -> bool:  # fmt: skip
    """Pretrain (or resume) ``pre_cfg`` into ``folder`` unless it is finished; whether it trained now. ``world``: the
    world's identity, for its ``ablate.json``."""
    if run_state(folder) == "finished":
        return False
    with run_lock(folder):
        return _pretrain(pre_cfg, data, dataset, stores, folder, inputs, world, progress)


def _pretrain(pre_cfg, data: str, dataset: str, stores: dict[str, str], folder: Path, inputs: dict, world: str,
              progress: bool) -> bool:  # fmt: skip
    state = run_state(folder)
    if state == "finished":  # pretrained by the process that held the lock
        return False
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "ablate.json", run_record(inputs, stores, folder, world))
    summary = pretrain(
        pre_cfg,
        data,
        dataset,
        _open(stores),
        folder,
        resume=state == "partial",
        store_paths=stores,
        progress=progress,
        echo=print if progress else lambda s: None,
    )
    if not summary.get("finished"):
        raise InputError(f"{folder}: pretraining stopped by {summary.get('stopped_by')}, not finished")
    return True


# -- every run of a table --------------------------------------------------------------------------------------------
def _pool_run(args: tuple) -> tuple[str, dict, NavSteps]:
    spec, data, dataset, out, split, instructions = args
    torch.set_num_threads(1)
    summary, steps = complete_nav_run(spec, data, dataset, out, split, instructions=instructions)
    return spec.key, summary, steps


def import_ray():
    """Ray, imported only when ``--executor ray`` is chosen (an optional dependency)."""
    try:
        import ray
    except ImportError as e:
        raise InputError(RAY_HINT) from e
    return ray


def _process_runs(runs: list[NavRun], args: tuple, jobs: int):
    """(key, metrics, steps) of each run, completed in ``jobs`` spawned processes, in completion order."""
    with ProcessPoolExecutor(min(jobs, len(runs)), mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(_pool_run, (s, *args)) for s in runs]
        for fut in as_completed(futures):
            yield fut.result()


def _ray_runs(runs: list[NavRun], args: tuple, jobs: int):
    """(key, metrics, steps) of each run, completed as Ray tasks of one CPU each, in completion order: on the
    cluster at ``RAY_ADDRESS`` when it is set, else on a local Ray of ``jobs`` CPUs."""
    ray = import_ray()
    if not ray.is_initialized():
        kwargs = {} if os.environ.get("RAY_ADDRESS") else {"num_cpus": jobs, "include_dashboard": False}
        ray.init(log_to_driver=False, **kwargs)
    remote = ray.remote(num_cpus=1)(_pool_run)
    pending = [remote.remote((s, *args)) for s in runs]
    while pending:
        (ref,), pending = ray.wait(pending, num_returns=1)
        yield ray.get(ref)


def run_pending(
    specs: list[NavRun],
    data: str,
    dataset: str,
    out: Path,
    split: str,
    jobs: int,
    progress: bool,
    echo: Callable[[str], None],
    instructions: str = "given",
    executor: str = "local",
) -> tuple[dict[str, dict], NavSteps]:
    """Complete every run of ``specs`` (distinct keys): in this process, in ``jobs`` processes side by side, or
    (``executor="ray"``) as Ray tasks; a run outside this process has ``train.threads=1``."""
    results, steps = {}, NavSteps()
    name = scored_name(split, instructions)
    todo = [s for s in specs if not (out / "runs" / s.key / "eval" / f"{name}.json").exists()]
    for s in todo:  # before anything is scored: one unscorable record would stop the table half done
        run = out / "runs" / s.key
        scored = (run / "submission" / f"{name}.json").exists()
        if run_state(run) == "finished" and not scored and not checkpoint_of(run).exists():
            raise _unscorable(run, split)
    for s in specs:
        if s not in todo:
            results[s.key], _ = complete_nav_run(s, data, dataset, out, split, instructions=instructions)
    if todo and (executor == "ray" or (jobs > 1 and len(todo) > 1)):
        one = [replace(s, cfg=replace(s.cfg, train=replace(s.cfg.train, threads=1))) for s in todo]
        args = (data, dataset, str(out), split, instructions)
        done = _ray_runs(one, args, jobs) if executor == "ray" else _process_runs(one, args, jobs)
        for n, (key, summary, st) in enumerate(done, 1):
            results[key] = summary
            steps.add(st)
            echo(f"  run {n}/{len(one)} done: runs/{key}")
        return results, steps
    todo.sort(key=lambda s: is_locked(out / "runs" / s.key))  # runs another process completes now: last
    for n, s in enumerate(todo, 1):
        echo(f"  run {n}/{len(todo)}: runs/{s.key} ({run_state(out / 'runs' / s.key)})")
        results[s.key], st = complete_nav_run(s, data, dataset, out, split, progress, instructions, echo)
        steps.add(st)
    return results, steps


def check_restored_runs(specs: dict[str, NavRun], pretrains: dict[str, tuple], out: Path) -> None:
    """Before any work: every store of the table opens (its meta against its arrays), and every run or pretraining
    that holds a checkpoint matches the stores it continues or is scored with (:func:`match_checkpoint`)."""
    opened: dict[tuple, object] = {}
    folders = [(out / "runs" / key, spec.stores, "nav") for key, spec in specs.items()]
    folders += [(folder, paths, "pretrain") for _, paths, folder, _ in pretrains.values()]
    for folder, paths, kind in folders:
        key = tuple(sorted(paths.items()))
        if key not in opened:
            opened[key] = _open(paths)
        last = folder / "last.pt"
        if last.is_file():
            match_checkpoint(opened[key], load_checkpoint(last, kind=kind), f"the run {rel(folder, out)}", last)


# -- the BEV stores of the detector rows -----------------------------------------------------------------------------
def untrained_folder(det_cfg, shards: str, out: Path) -> Path:
    """``out/det/untrained/<key>``: where :func:`untrained_bev_store` puts the store of ``det_cfg`` over ``shards``."""
    return out / "det" / "untrained" / run_key(det_cfg, shards_digest(shards))


def untrained_bev_store(det_cfg, shards: str, out: Path, progress: bool = False) -> tuple[Path, bool]:
    """The BEV store of ``det_cfg``'s detector at its random initialisation (``torch.manual_seed(train.seed)``) over
    every viewpoint of ``shards``, under ``out/det/untrained/<key>``; (store path, whether it was written now)."""
    folder = untrained_folder(det_cfg, shards, out)
    store = folder / "bev_store"
    if (store / "meta.json").exists():
        return store, False
    folder.mkdir(parents=True, exist_ok=True)
    write_json(
        folder / "untrained.json",
        {
            "config": det_dict(det_cfg),
            "shards": provenance_path(shards, folder),
            "seed": det_cfg.train.seed,
            "init": "random (torch.manual_seed(seed))",
        },
    )
    torch.manual_seed(det_cfg.train.seed)
    device = resolve_device(det_cfg.train.device, "detector train.device")
    model = build_model(det_cfg).to(device).eval()
    reader = open_reader(shards)
    extract(
        model,
        det_cfg,
        reader,
        reader.keys(),
        store,
        float16=False,
        batch_size=det_cfg.train.batch_size,
        workers=0,
        device=device,
        ckpt=f"untrained (random initialisation, seed {det_cfg.train.seed})",
        progress=progress,
    )
    return store, True


def store_checkpoint(store: Path) -> Path:
    """The detector checkpoint that extracted the BEV store ``store``: ``meta.json``'s ``checkpoint``, relative to
    the store folder (as ``bsg extract-bev`` and ``bsg det-table`` write it)."""
    meta = json.loads((store / "meta.json").read_text())
    ckpt = meta.get("checkpoint")
    path = store / ckpt if ckpt else None
    if path is not None and not path.is_file() and (store.parent / ckpt).is_file():
        path = store.parent / ckpt  # a bsg det-table store written before 2026-12-24 names it from the run folder
    if path is None or not path.is_file():
        raise InputError(
            f"{store / 'meta.json'}: checkpoint {ckpt!r} -> {path}: no such file (expected the detector checkpoint "
            "that extracted this store, to score it on --shards; leave --shards out to skip detection scores)"
        )
    return path


def score_store_detector(store: Path, digest: str, shards: str, split: str, out: Path, steps, progress: bool) -> dict:
    """The detection scores of the detector behind ``store`` on ``split`` of ``shards`` (``m3d2 eval``), in
    ``out/det/stores/<digest[:16]>/`` (predictions, eval); once evaluated, the checkpoint is not needed again."""
    folder = out / "det" / "stores" / digest[:16]
    summary = score_checkpoint(lambda: store_checkpoint(store), shards, split, folder, steps, progress)
    return {"det_run": rel(folder, out), "det": {k: float(summary[k]) for k in DET_METRICS}}
