"""The content of ``<table>.json``: each row's seeds from their scored runs, mean and std, beside the paper's row."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from bsg.experiments.identity import TableDigests
from bsg.experiments.plan import CURVE_METRICS, DET_METRICS, LABELS, NAV_METRICS, Row, TableInputs
from bsg.experiments.runs import NavRun, checkpoint_of, rel
from bsg.experiments.table import stats
from bsg.runtime.curve import validation_curve
from bsg.runtime.run import provenance_path

SEED_INFO = ("det_run", "det_seed", "det", "det_nav", "pretrain_run", "pretrain_seed")  # a seed's entry keeps these
PAPER_NOTE = (
    "the paper's rows are real Matterport3D / R2R / REVERIE val unseen after pretraining; ours are the procedural "
    "world's split at this budget"
)


def seed_entry(spec: NavRun, info: dict, summary: dict, bev: str, out: Path, name: str, metrics) -> dict:
    """One seed of a row: its run's files, scores (the table's ``metrics`` and every eval-nav metric), what it read
    besides (:data:`SEED_INFO`, the row's BEV store), its learning curve (``[step, sr, spl]`` of every validation,
    from ``log.jsonl`` when the run has it), its steps and whether it was adopted."""
    folder = out / "runs" / spec.key
    entry = {
        "seed": spec.cfg.train.seed,
        "run": rel(folder, out),
        "config": rel(folder / "config.yaml", out),
        "checkpoint": rel(checkpoint_of(folder), out),
        "eval": rel(folder / "eval" / f"{name}.json", out),
        "metrics": {k: float(summary[k]) for k in metrics},
        "summary": {k: float(v) for k, v in summary.items()},  # every eval-nav metric (TL, NE, OSR, ...)
    }
    entry |= {k: v for k, v in info.items() if k in SEED_INFO}
    if bev == "store":  # given, outside the table folder
        entry["bev_store"] = provenance_path(info["store"], out)
    elif bev != "given":
        entry["bev_store"] = rel(Path(info["store"]), out)
    if (folder / "log.jsonl").exists():  # the learning curve: every validation's metrics by step
        entry["curve"] = validation_curve(folder / "log.jsonl", CURVE_METRICS)
    run_json = folder / "run.json"
    if run_json.exists():  # the steps a time budget gave (they differ between CPUs) and the selected one
        meta = json.loads(run_json.read_text())
        entry |= {"steps": meta.get("steps"), "best_step": (meta.get("best") or {}).get("step")}
    record = folder / "ablate.json"
    if record.exists() and "adopted" in (recorded := json.loads(record.read_text())):
        entry["adopted_from"] = recorded["adopted"]["from"]
    return entry


def row_result(r: Row, per_seed: list[dict], dataset: str, scored_det: bool, metrics) -> dict:
    """A row of ``<table>.json``: its seeds' runs, mean and std, the paper's row; with detectors (``scored_det``)
    their runs' mean and std, each distinct detector run counted once."""
    nav = stats([e["metrics"] for e in per_seed], metrics)
    row = {
        "name": r.name,
        "overrides": list(r.overrides),
        "bev": r.bev,
        "init": r.init,
        "seeds": [e["seed"] for e in per_seed],
        "runs": [e["run"] for e in per_seed],
        "configs": [e["config"] for e in per_seed],
        "checkpoints": [e["checkpoint"] for e in per_seed],
        **nav,
        "per_seed": per_seed,
        "paper": {**r.paper.get(dataset, {}), **({"det": r.paper["det"]} if "det" in r.paper else {})},
        "note": "; ".join(filter(None, [r.note, r.paper.get("note", "")])),
    }
    if r.det is not None or scored_det:
        distinct = {e["det_run"]: e["det"] for e in per_seed}  # detector runs shared by navigator seeds count once
        det = stats(list(distinct.values()), DET_METRICS)
        row |= {
            "det_overrides": list(r.det.overrides) if r.det is not None else [],
            "det_runs": list(distinct),
            "det_mean": det["mean"],
            "det_std": det["std"],
        }
        if all("det_nav" in e for e in per_seed):  # the same detectors on the navigation world (--det-shards)
            nav_det = stats(list({e["det_run"]: e["det_nav"] for e in per_seed}.values()), DET_METRICS)
            row |= {"det_nav_mean": nav_det["mean"], "det_nav_std": nav_det["std"]}
    return row


def table_result(table: str, source: str, rows: list[dict], inp: TableInputs, configs: dict, digests: TableDigests,
                 out: Path, split: str, instructions: str, budget: str, det_scored: bool) -> dict:  # fmt: skip
    """The content of ``<table>.json``: the rows with what they came from (configs, world, stores, builds)."""
    stores = (("bev", inp.bev), ("pano", inp.pano), ("objects", inp.objects))
    store_rows = [r["name"] for r in rows if r["bev"] == "store"]
    return {
        "table": table,
        "source": source,
        "dataset": inp.dataset,
        "split": split,
        "instruction_mode": instructions,
        "budget": budget,
        "units": "rates as fractions in [0, 1] (the markdown and the PNG show percent)",
        "metrics": list(NAV_METRICS[inp.dataset]),
        "det_metrics": list(DET_METRICS) if det_scored else [],
        **configs,
        "world": {"path": provenance_path(inp.data, out), "digest": digests.world},
        "stores": {k: {"path": provenance_path(p, out), "digest": digests.store(str(p))} for k, p in stores if p},
        "bev_stores": {
            name: {"path": provenance_path(inp.bev_stores[name], out), "digest": digests.store(inp.bev_stores[name])}
            for name in store_rows
        },
        "shards": None if inp.shards is None else provenance_path(inp.shards, out),
        "depth_shards": None if inp.depth_shards is None else provenance_path(inp.depth_shards, out),
        "det_shards": None if inp.det_shards is None else provenance_path(inp.det_shards, out),
        "paper_note": PAPER_NOTE,
        "rows": rows,
    }


def score_rows(plan: list[tuple[Row, list[NavRun], list[dict]]], results: dict[str, dict], det_info: dict, table: str,
               dataset: str, out: Path, name: str, echo: Callable[[str], None]) -> list[dict]:  # fmt: skip
    """The rows of ``<table>.json`` from the runs' scores ``results`` (key -> eval-nav's mean metrics), each echoed;
    ``plan`` per row its runs and what each seed read besides, ``name`` the scores' name (:func:`scored_name`)."""
    metrics = NAV_METRICS[dataset]
    out_rows = []
    for n, (r, runs, infos) in enumerate(plan, 1):
        per_seed = [seed_entry(s, info, results[s.key], r.bev, out, name, metrics) for s, info in zip(runs, infos)]
        scored_det = r.bev == "store" and "det" in det_info[r.name][0]
        row = row_result(r, per_seed, dataset, scored_det, metrics)
        out_rows.append(row)
        m = row["mean"]
        echo(
            f"[{n}/{len(plan)}] {table} {r.name}: "
            + "  ".join(f"{LABELS[k]} {100 * m[k]:.2f}" for k in metrics)
            + f"  ({len(runs)} seed{'s' if len(runs) > 1 else ''})"
        )
    return out_rows
