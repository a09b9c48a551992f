"""One ablation table end to end: plan its runs, take over records, make the detector rows' stores, run what is
pending, score it and assemble ``<table>.json`` (:func:`run_ablation`).

Every (row, seed) is one content-addressed navigator run ``DIR/runs/<key>`` (:mod:`bsg.experiments.identity`), so a
row shared between tables (the full model with the default switches is row 4 of ``components``, ``|Omega^n| = 9``,
``w/ BEV updating`` and the full decision space) is one folder, computed once; each step of a run is resumable
(:mod:`bsg.experiments.runs`)::

    DIR/runs/<key>/                   a navigator run (see bsg.experiments.runs)
    DIR/det/runs/<key>/               detector tables: a ``bsg det-table`` run (train, m3d2 eval, BEV store)
    DIR/det/runs/<key>/over/<digest>/ with ``det_shards``: that detector over the navigation build (eval, BEV store)
    DIR/det/untrained/<key>/bev_store the ``w/o detection`` store: an untrained detector's BEV encoder
    DIR/det/stores/<digest>/          ``bev-stores``: a given store's detector scored (predictions/, eval/)
    DIR/pretrain/<key>/               the pretraining table: a ``bsg pretrain`` run its pretrained row starts from
    DIR/<table>.md, DIR/<table>.json, DIR/<table>.png

The detector tables (``bev-models``, ``z``, ``targets``) run each detector variant of
:mod:`bsg.experiments.det_table` (its content-addressed runs and resumable steps, under ``DIR/det``) and then the
full navigator on that variant's BEV store; one row holds the detection mAP / mAR and the navigation scores. With
``det_shards`` (``--det-shards``) the detectors train on another build than the navigation world's ``--shards`` (a
larger world; their keys are ``bsg det-table``'s on that build, so its finished runs, copied or hard-linked into
``DIR/det/runs``, are reused): the row's detection scores are the detector's on that build's split, as in the
detector's own table, and each detector is also scored on the same split of ``--shards`` and its BEV store extracted
over every viewpoint of it (:func:`bsg.experiments.det_table.extract_over`), the store its navigator runs read.
``bev-stores`` takes the stores instead (``--bev-store NAME=PATH``, detectors trained elsewhere, at any budget): one
full-model row per store, and with ``--shards`` the detector named in each store's ``meta.json`` scored on the same
split of that build, under ``DIR/det/stores/<store digest>/`` (``predictions/``, ``eval/``). Its runs are the runs
of the other tables on the same store (same keys), so finished ones are reused. The detector steps always run in
this process.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from bsg.det.config import to_dict as det_dict
from bsg.experiments.adopt import adopt_records
from bsg.experiments.det_table import (
    Steps,
    complete_run,
    extract_over,
    over_folder,
    run_key,
    shards_digest,
    variant_configs,
)
from bsg.experiments.identity import TableDigests, key_inputs, nav_key
from bsg.experiments.plan import (
    DET_METRICS,
    DET_TABLES,
    Row,
    TableInputs,
    needed_stores,
    pretrain_config,
    pretrain_stores,
    row_configs,
    select_rows,
)
from bsg.experiments.result import score_rows, table_result
from bsg.experiments.runs import (
    EXECUTORS,
    NavRun,
    NavSteps,
    check_restored_runs,
    checkpoint_of,
    complete_pretrain_run,
    import_ray,
    rel,
    run_pending,
    run_state,
    score_store_detector,
    scored_name,
    shorter_run,
    untrained_bev_store,
    untrained_folder,
)
from bsg.nav.data import get_spec
from bsg.navigator.config import NavConfig, to_dict, to_yaml
from bsg.runtime.distributed import resolve_device
from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic


@dataclass
class Plan:
    """The planned runs: per row its runs (one per seed) and what each seed read besides (detector and pretraining
    runs); the distinct navigator runs by key and the pretraining runs by key (config, stores, folder, inputs)."""

    rows: list[tuple[Row, list[NavRun], list[dict]]] = field(default_factory=list)
    specs: dict[str, NavRun] = field(default_factory=dict)
    pretrains: dict[str, tuple] = field(default_factory=dict)


def _check_path(option: str, path, what: str) -> None:
    if path is None:
        raise InputError(f"{option}: required ({what})")
    if not Path(path).exists():
        raise InputError(f"{option} {path}: no such store (expected {what})")


def check_inputs(table: str, rows: tuple[Row, ...], inp: TableInputs, configs: dict, dry_run: bool) -> None:
    """Before any work: the world, every store and build the rows read exist, and the configs they need are given
    (``configs``: what -> config or None: the navigator's, the detector's, the pretraining's); their devices resolve
    (not for a dry run: it writes the configs for another machine)."""
    if not Path(inp.data, "connectivity").is_dir():
        raise InputError(f"--data {inp.data}: no connectivity folder (expected a world written by 'm3d2 synth')")
    _check_path("--pano", inp.pano, "a panoramic store written by 'bsg extract-pano', or a DUET .hdf5 file")
    if any(r.bev == "given" and "policy.branch=pano" not in r.overrides for r in rows):
        _check_path("--bev", inp.bev, "a BEV store written by 'bsg extract-bev'")
    if get_spec(inp.dataset).object_goal:
        _check_path("--objects", inp.objects, "an object store written by 'bsg extract-objects', for RGS on REVERIE")
    for r in rows:
        if r.bev == "store" and not Path(inp.bev_stores[r.name], "meta.json").is_file():
            raise InputError(
                f"--bev-store {r.name}={inp.bev_stores[r.name]}: no BEV store there (expected a folder written by "
                "'bsg extract-bev', with meta.json)"
            )
    for flag, build in (("--shards", inp.shards), ("--det-shards", inp.det_shards)):
        if build is not None and not Path(build).is_dir():
            raise InputError(f"{flag} {build}: no such build folder (expected a 'm3d2 build' output)")
    if inp.det_shards is not None and not any(r.bev == "variant" for r in rows):
        raise InputError(
            f"--det-shards {inp.det_shards}: table {table} trains no detector (only bev-models, z and targets do)"
        )
    det_rows = [r for r in rows if r.bev in ("untrained", "variant")]
    if det_rows:
        names = ", ".join(r.name for r in det_rows)
        if inp.shards is None:
            raise InputError(f"--table {table}: row(s) {names} need --shards (a 'm3d2 build' folder)")
        if configs["detector train.device"] is None:
            raise InputError(f"--table {table}: row(s) {names} need a detector config (--det-config)")
    pre_rows = [r.name for r in rows if r.init == "pretrain"]
    if pre_rows and configs["pretraining train.device"] is None:
        raise InputError(f"--table {table}: row(s) {', '.join(pre_rows)} need a pretraining config (--pretrain-config)")
    if inp.depth_shards is None and any(r.det is not None and r.det.depth for r in rows):
        raise InputError(
            f"--table {table}: the bevdepth variant needs --depth-shards (a 'm3d2 build --with-depth' build)"
        )
    if not dry_run:
        for what, cfg in configs.items():
            if cfg is not None:
                resolve_device(cfg.train.device, what)


# -- the BEV stores of the detector rows -----------------------------------------------------------------------------
def _variant_stores(r: Row, inp: TableInputs, det_base, det_seeds: int, split: str, out: Path, steps: NavSteps,
                    dry_run: bool, progress: bool, echo: Callable[[str], None]) -> list[dict]:  # fmt: skip
    """Per detector seed of the variant row ``r``: its run trained and scored (a dry run: only its state), the BEV
    store its navigators read, its detection scores."""
    root = inp.depth_shards if r.det.depth else (inp.det_shards or inp.shards)
    per = []
    for cfg in variant_configs(det_base, r.det, det_seeds):
        run = out / "det" / "runs" / run_key(cfg, shards_digest(root))
        if dry_run:
            store = (over_folder(run, inp.shards) if inp.det_shards is not None else run) / "bev_store"
            made = "made" if (store / "meta.json").exists() else "to extract"
            echo(f"detector {r.name} seed {cfg.train.seed}: {rel(run, out)} ({run_state(run)}; store {made})")
            per.append({"store": str(store), "det_run": rel(run, out), "det_seed": cfg.train.seed})
            continue
        echo(f"detector {r.name} seed {cfg.train.seed}: {rel(run, out)}")
        summary = complete_run(cfg, root, run, split, steps.det, progress, store=inp.det_shards is None)
        entry = {
            "store": str(run / "bev_store"),
            "det_run": rel(run, out),
            "det_seed": cfg.train.seed,
            "det": {k: float(summary[k]) for k in DET_METRICS},
        }
        if inp.det_shards is not None:  # the navigator reads the detector over its own world
            store, over = extract_over(run, inp.shards, split, steps.det, progress)
            entry |= {"store": str(store), "det_nav": {k: float(over[k]) for k in DET_METRICS}}
        per.append(entry)
    return per


def detector_stores(rows: tuple[Row, ...], inp: TableInputs, det_base, det_seeds: int, split: str, out: Path,
                    steps: NavSteps, digests: TableDigests, dry_run: bool, progress: bool,
                    echo: Callable[[str], None]) -> dict[str, list[dict]]:  # fmt: skip
    """Row name -> per detector seed: the BEV store the row reads (made now; a dry run: where it is or will be),
    its detector run and scores; for ``bev-stores`` the given store, its detector scored when ``shards`` is given."""
    det_info: dict[str, list[dict]] = {}
    det_rows = [r for r in rows if r.bev in ("untrained", "variant")]
    if det_rows and not dry_run:
        steps.det = Steps()
    for r in det_rows:
        if r.bev == "variant":
            det_info[r.name] = _variant_stores(r, inp, det_base, det_seeds, split, out, steps, dry_run, progress, echo)
            continue
        if dry_run:
            store = untrained_folder(det_base, inp.shards, out) / "bev_store"
        else:
            store, new = untrained_bev_store(det_base, inp.shards, out, progress)
            steps.untrained += int(new)
        det_info[r.name] = [{"store": str(store), "det_run": rel(store.parent, out)}]
    for r in (r for r in rows if r.bev == "store"):
        path = inp.bev_stores[r.name]
        info = {"store": path}
        if inp.shards is not None and not dry_run:
            if steps.det is None:
                steps.det = Steps()
            echo(f"detector of {r.name}: scoring {path} on {split} of {inp.shards}")
            info |= score_store_detector(Path(path), digests.store(path), inp.shards, split, out, steps.det, progress)
        det_info[r.name] = [info]
    return det_info


# -- the runs --------------------------------------------------------------------------------------------------------
def plan_runs(rows: tuple[Row, ...], base: NavConfig, inp: TableInputs, det_info: dict, seeds: int,
              seeds_for: dict[str, int], pre_base, pre_seeds: int, digests: TableDigests,
              out: Path) -> Plan:  # fmt: skip
    """Every (row, seed) as a :class:`NavRun` keyed by what it computes from, rows sharing a run sharing its key;
    the pretraining run each finetuned seed starts from."""
    plan = Plan()
    for r in rows:
        runs, infos = [], []
        for i, cfg in enumerate(row_configs(base, r, seeds_for.get(r.name, seeds))):
            info = {}
            if r.bev == "given":
                row_bev = inp.bev
            else:
                info = det_info[r.name][0 if r.bev == "store" else i % len(det_info[r.name])]
                row_bev = info["store"]
            paths = needed_stores(cfg, inp.dataset, row_bev, inp.pano, inp.objects)
            store_digests = digests.stores(paths)
            init_key = init = None
            if r.init == "pretrain":
                pre_cfg = pretrain_config(pre_base, cfg, i, pre_seeds)
                pre_paths = pretrain_stores(inp.dataset, row_bev, inp.pano, inp.objects)
                pre_digests = digests.stores(pre_paths)
                init_key = nav_key(pre_cfg, inp.dataset, digests.world, pre_digests)
                folder = out / "pretrain" / init_key
                pre_inputs = key_inputs(pre_cfg, inp.dataset, digests.world, pre_digests)
                plan.pretrains.setdefault(init_key, (pre_cfg, pre_paths, folder, pre_inputs))
                init = str(folder)  # its checkpoint once it is trained (complete_pretrains)
                info = {**info, "pretrain_run": rel(folder, out), "pretrain_seed": pre_cfg.train.seed}
            key = nav_key(cfg, inp.dataset, digests.world, store_digests, init_key)
            inputs = key_inputs(cfg, inp.dataset, digests.world, store_digests, init_key)
            runs.append(plan.specs.setdefault(key, NavRun(key, cfg, paths, inputs, init)))
            infos.append(info)
        plan.rows.append((r, runs, infos))
    return plan


def _estimate(out: Path, states: dict[str, str], base: NavConfig, jobs: int) -> str:
    done = [
        json.loads((out / "runs" / k / "run.json").read_text()).get("train_minutes")
        for k, s in states.items()
        if s == "finished"
    ]
    done = [m for m in done if m]
    pending = sum(s != "finished" for s in states.values())
    if not pending:
        return "nothing to train"
    if done:
        per, how = float(np.mean(done)), "the mean training time of the finished runs"
    elif base.train.max_minutes > 0:
        per, how = base.train.max_minutes, "train.max_minutes per run, an upper bound"
    else:
        return "no estimate (train.max_minutes is 0 and no run has finished)"
    return f"about {per * pending / max(1, jobs):.1f} min of training at {jobs} job{'s' if jobs > 1 else ''} ({how})"


def echo_plan(table: str, plan: Plan, out: Path, base: NavConfig, jobs: int, echo: Callable[[str], None]) -> None:
    """The plan line (runs per state, how many grow, the time estimate) and the pretraining line."""
    states = {k: run_state(out / "runs" / k) for k in plan.specs}
    counts = {s: sum(v == s for v in states.values()) for s in ("finished", "partial", "missing")}
    missing = [k for k, v in states.items() if v == "missing"]
    grows = sum(shorter_run(plan.specs[k].inputs, out / "runs") is not None for k in missing)
    total = sum(len(runs) for _, runs, _ in plan.rows)
    per_row = sorted({len(runs) for _, runs, _ in plan.rows})
    seeds_text = "/".join(map(str, per_row)) + (" seeds" if per_row != [1] else " seed")
    echo(
        f"{table}: {len(plan.rows)} rows x {seeds_text} = {total} navigator runs, "
        f"{len(plan.specs)} distinct: {counts['finished']} finished, {counts['partial']} to resume, "
        f"{counts['missing']} to train"
        + (f" ({grows} of them grown from a shorter finished run)" if grows else "")
        + f"; {_estimate(out, states, base, jobs)}"
    )
    if plan.pretrains:
        n = len(plan.pretrains)
        todo = [pre for pre in plan.pretrains.values() if run_state(pre[2]) != "finished"]
        minutes = sum(pre[0].train.max_minutes for pre in todo)
        echo(
            f"pretraining first, in this process: {n} run{'s' if n > 1 else ''}, {len(todo)} to train"
            + (f" (at most {minutes:.1f} min: train.max_minutes)" if todo and minutes else "")
        )


def write_configs(plan: Plan, out: Path, det_rows: bool, echo: Callable[[str], None]) -> None:
    """A dry run's output: ``out/configs/<key>.yaml`` per run, ``pretrain-<key>.yaml`` per pretraining."""
    for key, spec in plan.specs.items():
        write_text_atomic(out / "configs" / f"{key}.yaml", to_yaml(spec.cfg))
    for key, (pre_cfg, *_) in plan.pretrains.items():
        write_text_atomic(out / "configs" / f"pretrain-{key}.yaml", to_yaml(pre_cfg))
    echo(
        f"dry run: wrote {len(plan.specs)} configs to {out / 'configs'}"
        + (f" and {len(plan.pretrains)} pretraining configs (pretrain-<key>.yaml)" if plan.pretrains else "")
        + (" (the keys of a detector row are final once its store exists)" if det_rows else "")
    )


def complete_pretrains(plan: Plan, inp: TableInputs, digests: TableDigests, out: Path, steps: NavSteps,
                       progress: bool, echo: Callable[[str], None]) -> dict[str, NavRun]:  # fmt: skip
    """Pretrain first (in this process); the runs then start from their pretraining's checkpoint, and those that
    will train record the world's identity."""
    for n, (pre_cfg, pre_paths, folder, pre_inputs) in enumerate(plan.pretrains.values(), 1):
        state = run_state(folder)
        echo(f"pretraining {n}/{len(plan.pretrains)} (seed {pre_cfg.train.seed}): {rel(folder, out)} ({state})")
        world_now = digests.world_identity() if state != "finished" else ""  # the identity, only when it trains
        steps.pretrained += complete_pretrain_run(
            pre_cfg, inp.data, inp.dataset, pre_paths, folder, pre_inputs, world_now, progress
        )
    specs = {k: replace(s, init=str(checkpoint_of(Path(s.init)))) if s.init else s for k, s in plan.specs.items()}
    return {
        k: s if run_state(out / "runs" / k) == "finished" else replace(s, world=digests.world_identity())
        for k, s in specs.items()
    }


def run_ablation(
    table: str,
    base: NavConfig,
    dataset: str,
    data: str,
    out: str | os.PathLike,
    *,
    pano: str | None = None,
    bev: str | None = None,
    objects: str | None = None,
    shards: str | None = None,
    depth_shards: str | None = None,
    det_shards: str | None = None,
    det_base=None,
    seeds: int = 3,
    det_seeds: int = 1,
    jobs: int = 1,
    executor: str = "local",
    only: tuple[str, ...] = (),
    seeds_for: dict[str, int] | None = None,
    pre_base=None,
    pre_seeds: int = 1,
    bev_stores: dict[str, str] | None = None,
    split: str = "val_unseen",
    instructions: str = "given",
    budget: str = "",
    dry_run: bool = False,
    adopt: bool = False,
    progress: bool = False,
    echo: Callable[[str], None] = print,
) -> tuple[dict, NavSteps]:
    """Complete every run of ``table`` (rows named in ``only``, or all) under ``out`` and return the table (the
    content of ``<table>.json``) with the step counts. ``det_base`` is the detector config of the untrained store
    (``components``) and of the detector variants (detector tables); navigator seed ``i`` reads the store of
    detector seed ``i mod det_seeds``; ``seeds_for[name]`` replaces ``seeds`` for that row (e.g. three seeds for the
    comparison the table is about, one for the others); a detector table's probes (variants the paper has no row
    of) run only when named in ``only``. ``bev_stores`` (name -> BEV store): the rows of
    ``bev-stores``, each store's detector scored on ``split`` of ``shards`` when ``shards`` is given.
    ``det_shards``: the build the detector variants train on, when it is not ``shards`` (``depth_shards`` is then its
    ``--with-depth`` build); see the module docstring. ``dry_run``:
    print the plan, write ``out/configs/<key>.yaml``, run nothing. ``adopt``: :func:`adopt_records` before anything
    runs. ``executor``: ``local`` (this process, or ``jobs`` processes) or ``ray`` (the pending navigator runs as Ray
    tasks, see :func:`bsg.experiments.runs.run_pending`)."""
    seeds_for = dict(seeds_for or {})
    counts = {"--seeds": seeds, "--det-seeds": det_seeds, "--pretrain-seeds": pre_seeds, "--jobs": jobs}
    rows, source = select_rows(table, dataset, only, counts, seeds_for, bev_stores)
    inp = TableInputs(data, dataset, pano, bev, objects, shards, depth_shards, det_shards, dict(bev_stores or {}))
    configs = {"train.device": base, "detector train.device": det_base, "pretraining train.device": pre_base}
    check_inputs(table, rows, inp, configs, dry_run)
    if executor not in EXECUTORS:
        raise InputError(f"--executor {executor}: expected one of {', '.join(EXECUTORS)}")
    if executor == "ray" and not dry_run:
        import_ray()  # before any work: a missing Ray is a one-line error, not a half-run table
    out, steps, digests = Path(out), NavSteps(), TableDigests(data, dataset)
    det_info = detector_stores(rows, inp, det_base, det_seeds, split, out, steps, digests, dry_run, progress, echo)
    plan = plan_runs(rows, base, inp, det_info, seeds, seeds_for, pre_base, pre_seeds, digests, out)
    if adopt:
        adopted = adopt_records(plan.specs, plan.pretrains, out, digests.world_identity(), move=not dry_run, echo=echo)
        echo(
            f"--adopt: {len(adopted)} record{'s' if len(adopted) != 1 else ''} "
            + ("would be adopted" if dry_run else "adopted")
        )
    echo_plan(table, plan, out, base, jobs, echo)
    det_rows = any(r.bev in ("untrained", "variant") for r in rows)
    if dry_run:
        write_configs(plan, out, det_rows, echo)
        return {"table": table, "dry_run": True, "runs": {k: s.stores for k, s in plan.specs.items()}}, steps
    check_restored_runs(plan.specs, plan.pretrains, out)
    specs = complete_pretrains(plan, inp, digests, out, steps, progress, echo)
    pending = list(specs.values())
    results, nav_steps = run_pending(pending, data, dataset, out, split, jobs, progress, echo, instructions, executor)
    steps.add(nav_steps)
    rows_out = score_rows(plan.rows, results, det_info, table, dataset, out, scored_name(split, instructions), echo)
    used = {
        "base_config": to_dict(base),
        "det_base_config": det_dict(det_base) if det_rows else None,
        "pretrain_base_config": to_dict(pre_base) if any(r.init == "pretrain" for r in rows) else None,
    }
    det_scored = table in DET_TABLES or (any(r.bev == "store" for r in rows) and shards is not None)
    result = table_result(table, source, rows_out, inp, used, digests, out, split, instructions, budget, det_scored)
    return result, steps
