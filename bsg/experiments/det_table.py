"""Detector ablation tables (view transformers, Z anchors, box targets, decoders) beside the paper's rows.

A table is a list of :class:`Variant` (a name, ``--set`` overrides, the paper's row). Every (variant, seed) is
one content-addressed run folder ``DIR/runs/<key>``, ``key`` the hash of the resolved detector config and the
digest of the shards' ``manifest.json``, so the same variant in another table, or a rerun, reuses it::

    DIR/runs/<key>/            train-det run folder (config.yaml, run.json, last.pt, best.pt, log.jsonl)
    DIR/runs/<key>/predictions/<split>.parquet
    DIR/runs/<key>/eval/<split>/metrics_summary.json, metrics_details.json (``m3d2 eval``)
    DIR/runs/<key>/eval_aabb/<split>/  box_mode aabb only: scored on axis-aligned ground truth (the paper's '*')
    DIR/runs/<key>/bev_store/  BEV feature store of every viewpoint (``bsg extract-bev``; meta.json marks it complete)
    DIR/runs/<key>/over/<digest>/  the detector over another build (``bsg ablate --det-shards``): predictions/,
                               eval/, bev_store/ (``digest``: 16 hex digits of that build's manifest digest)
    DIR/<table>.md, DIR/<table>.json, DIR/<table>.png  (``<table>-<split>.*`` for a split other than val_unseen)

Each step is skipped when its output is complete: training when ``run.json`` says ``finished`` (resumed from
``last.pt`` when it is there and not finished), predictions when the Parquet file exists (written atomically),
the evaluation when ``metrics_details.json`` exists (written after the summary), the store when ``meta.json``
exists (written last). Paper rows: real Matterport3D^2, IoU 0.5, mAP / mAR (``paper/bsg-iccv2023.tex``).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from torch.utils.data import DataLoader

from bsg.det.boxes import axis_aligned
from bsg.det.checkpoint import load_model
from bsg.det.config import DetConfig, key_dict, to_dict
from bsg.det.data import build_dataset, collate, open_reader
from bsg.det.engine import train
from bsg.det.predict import predict, predictions_table, write_predictions
from bsg.det.tta import TestTimeAugment
from bsg.det.validation import m3d2_evaluator
from bsg.experiments.records import export
from bsg.experiments.table import check_selection, mean_std
from bsg.runtime.config import apply_overrides
from bsg.runtime.curve import validation_curve
from bsg.runtime.distributed import resolve_device
from bsg.runtime.run import provenance_path, write_table_files
from bsg.writers.bev import extract
from m3d2.errors import InputError
from m3d2.eval import evaluate, evaluate_loaded, write_results
from m3d2.eval import load_config as load_eval_config
from m3d2.eval.evaluate import DETAILS_FILE, SUMMARY_FILE, TP_DISTANCE
from m3d2.eval.ground_truth import GroundTruth, load_ground_truth
from m3d2.eval.predictions import load_predictions
from m3d2.geometry import canonical_boxes
from m3d2.shards.manifest import read_manifest

METRICS = ("mAP@0.25", "mAR@0.25", "mAP@0.50", "mAR@0.50")
TP_METRICS = ("mATE", "mASE", "mAOE")  # m3d2 eval's true-positive errors (metrics_summary.json "tp_errors")


@dataclass(frozen=True)
class Variant:
    """One row: ``overrides`` (``section.key=value``) on the base config; ``paper`` the paper's metrics (keys of
    :data:`METRICS`) with ``source`` / ``note``, empty when the paper has no such row; ``depth`` when the variant
    trains on the ``--with-depth`` build."""

    name: str
    overrides: tuple[str, ...]
    paper: dict = field(default_factory=dict)
    depth: bool = False


def _paper(m_ap: float, m_ar: float, source: str, note: str = "") -> dict:
    row = {"mAP@0.50": m_ap, "mAR@0.50": m_ar, "source": source}
    return row | ({"note": note} if note else {})


_T9 = "Table 8 (table:bevmodels), Matterport3D^2 val unseen, IoU 0.5"
_TZ = "table:bevpoint (reference points Z), IoU 0.5"
_TO = "table:OBB (OBB vs AABB), IoU 0.5"
_STAR = "'*': scored on AABB annotations; ours are scored on the builder's oriented boxes"

TABLES: dict[str, tuple[Variant, ...]] = {
    "view-transformers": (
        Variant("LSS", ("model.view_transformer=lss",), _paper(0.188, 0.270, _T9)),
        Variant("BEVDepth", ("model.view_transformer=bevdepth",), _paper(0.252, 0.443, _T9), depth=True),
        Variant("BEVFormer", ("model.view_transformer=bevformer",), _paper(0.299, 0.488, _T9)),
        # not in the paper: the BEVFormer-style model with the depth PNGs as a training-only image-view target
        Variant("BEVFormer + depth aux", ("model.view_transformer=bevformer", "model.dense_depth_aux=true"),
                depth=True),
    ),
    "z": (
        Variant("Z=2", ("model.num_z=2",), _paper(0.260, 0.443, _TZ)),
        Variant("Z=4", ("model.num_z=4",), _paper(0.299, 0.488, _TZ)),
        Variant("Z=8", ("model.num_z=8",), _paper(0.266, 0.438, _TZ)),
    ),
    "targets": (
        Variant("OBB", ("model.box_mode=obb",), _paper(0.299, 0.488, _TO)),
        Variant("AABB", ("model.box_mode=aabb",), _paper(0.266, 0.491, _TO, _STAR)),
        # not in the paper: oriented boxes with the yaw written modulo a quarter turn (bsg.det.boxes.quarter_turn_form)
        Variant("OBB, sincos4", ("model.box_mode=obb", "model.yaw_code=sincos4")),
    ),
    # not a table of the paper: its BEVFormer has the deformable decoder; the global one is what every detector
    # recorded before 2026-12-24 had, the image attention is DETR3D's decoder on top (bsg.det.head)
    "decoder": (
        Variant("global attention", ("model.decoder_attention=global", "model.decoder_image_attention=false")),
        Variant("deformable", ("model.decoder_attention=deformable", "model.decoder_image_attention=false"),
                _paper(0.299, 0.488, _T9, "the paper's BEVFormer row")),
        Variant("deformable + image attention",
                ("model.decoder_attention=deformable", "model.decoder_image_attention=true")),
    ),
}


def shards_digest(root: str | os.PathLike) -> str:
    """sha256 of the build's manifest (keys sorted; the manifest has no timestamps, so equal builds agree)."""
    return hashlib.sha256(json.dumps(read_manifest(root), sort_keys=True).encode()).hexdigest()


def run_key(cfg: DetConfig, digest: str) -> str:
    """16 hex digits naming the run of ``cfg`` on the build with manifest ``digest``."""
    blob = json.dumps({"config": key_dict(to_dict(cfg)), "shards": digest}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def variant_configs(base: DetConfig, variant: Variant, seeds: int) -> list[DetConfig]:
    """The resolved config of each seed: ``base`` + ``variant.overrides`` + ``train.seed = base seed + i``."""
    s0 = base.train.seed
    return [apply_overrides(base, [*variant.overrides, f"train.seed={s0 + i}"]) for i in range(seeds)]


def _finished(run: Path) -> bool:
    path = run / "run.json"
    return path.exists() and bool(json.loads(path.read_text()).get("finished"))


def _checkpoint(run: Path) -> Path:
    return run / "best.pt" if (run / "best.pt").exists() else run / "last.pt"


def _evaluated(eval_dir: Path) -> bool:
    """The evaluation files exist and hold the true-positive errors (one written before ``m3d2 eval`` had them is
    redone from the stored predictions)."""
    summary = eval_dir / SUMMARY_FILE
    return (eval_dir / DETAILS_FILE).exists() and summary.exists() and "tp_errors" in json.loads(summary.read_text())


def learning_curve(run: Path) -> list[list[float]]:
    """``[step, val mAP@0.25, val mAP@0.50]`` of every validation in ``run/log.jsonl`` (a step logged again after
    a resume keeps its last line)."""
    path = run / "log.jsonl"
    return validation_curve(path, ("mAP@0.25", "mAP@0.50")) if path.exists() else []


def _per_class(summary: dict) -> dict[str, dict]:
    return {c: {"AP@0.25": float(e["AP@0.25"]), "AP@0.50": float(e["AP@0.50"]), "n_gt": int(e["n_gt"])}
            for c, e in summary["per_class"].items()}  # fmt: skip


@dataclass
class Steps:
    """How many times each step ran (not skipped) in one :func:`run_table` call."""

    trained: int = 0
    predicted: int = 0
    evaluated: int = 0
    extracted: int = 0


def complete_run(
    cfg: DetConfig,
    shards: str,
    run: Path,
    split: str,
    steps: Steps,
    progress: bool = False,
    tta: TestTimeAugment | None = None,
    store: bool = True,
) -> dict:
    """Train, predict ``split``, evaluate and extract the BEV store into ``run``, skipping complete steps; returns
    the evaluation's ``metrics_summary.json``. With an active ``tta`` the predictions and evaluations are
    ``<split>-<tta.tag>`` (the plain ones stay). ``store=False`` leaves the BEV store out (a detector whose store
    is extracted over another build, :func:`extract_over`). A finished run without checkpoints (a record restored
    with ``--restore``) that holds the evaluation is taken from it: its predictions and BEV store need the
    checkpoint, so they stay missing; one that must score another split is an error naming the folder."""
    quiet = {"progress": progress, "echo": (print if progress else lambda s: None)}
    if not _finished(run):
        reader = open_reader(shards)
        resume = (run / "last.pt").exists()
        summary = train(cfg, reader, run, resume=resume, evaluator=m3d2_evaluator(shards, cfg.data.val_split), **quiet)
        if not summary.get("finished"):
            raise InputError(f"{run}: training stopped by {summary.get('stopped_by')}, not finished")
        steps.trained += 1
    name = f"{split}-{tta.tag}" if tta is not None and tta.active else split
    preds = run / "predictions" / f"{name}.parquet"
    eval_dir = run / "eval" / name
    aabb_dir = run / "eval_aabb" / name  # box_mode aabb only
    bev_store = run / "bev_store"
    stored = not store or (bev_store / "meta.json").exists()
    evaluated = _evaluated(eval_dir) and (cfg.model.box_mode != "aabb" or _evaluated(aabb_dir))
    if not _checkpoint(run).exists():  # a restored record: its scores or nothing
        if not evaluated:
            raise InputError(f"{run}: finished but has no best.pt or last.pt (a record restored without checkpoints?), "
                             f"so {name} cannot be scored; remove the folder to retrain it")  # fmt: skip
    elif not (preds.exists() and evaluated and stored):
        device = resolve_device(cfg.train.device, "train.device")
        model, ckpt_cfg = load_model(_checkpoint(run), device)
        reader = open_reader(shards)
        if not preds.exists():
            predict_split(model, ckpt_cfg, reader, shards, split, device, preds, progress, tta)
            steps.predicted += 1
        if not _evaluated(eval_dir):
            write_results(evaluate(shards, split, preds), eval_dir)
            steps.evaluated += 1
        if ckpt_cfg.model.box_mode == "aabb" and not _evaluated(aabb_dir):
            gt = aabb_ground_truth(load_ground_truth(shards, split))
            write_results(evaluate_loaded(gt, load_predictions(preds, gt), load_eval_config()), aabb_dir)
            steps.evaluated += 1
        if not stored:
            _extract_store(model, ckpt_cfg, reader, run, bev_store, device, progress)
            steps.extracted += 1
    summary = json.loads((eval_dir / SUMMARY_FILE).read_text())
    if (aabb_dir / SUMMARY_FILE).exists():
        summary["on_aabb_annotations"] = json.loads((aabb_dir / SUMMARY_FILE).read_text())
    return summary


def _extract_store(model, cfg: DetConfig, reader, run: Path, store: Path, device, progress: bool) -> None:
    """The BEV store of every viewpoint of ``reader`` (``bsg extract-bev``), naming ``run``'s checkpoint relative to
    the store."""
    extract(model, cfg, reader, reader.keys(), store, float16=False, batch_size=cfg.train.batch_size, workers=0,
            device=device, ckpt=provenance_path(_checkpoint(run), store), progress=progress)  # fmt: skip


def over_folder(run: Path, shards: str | os.PathLike) -> Path:
    """Where :func:`extract_over` writes the finished detector ``run`` over the build ``shards``."""
    return run / "over" / shards_digest(shards)[:16]


def extract_over(run: Path, shards: str, split: str, steps: Steps, progress: bool = False) -> tuple[Path, dict]:
    """The finished detector ``run`` over another build than the one it trained on (the navigation world of a
    detector trained on a larger one): its scores on ``split`` of ``shards`` and its BEV store of every viewpoint,
    in :func:`over_folder` (``predictions/``, ``eval/``, ``bev_store/``), skipping what is complete; returns
    (store, the evaluation's ``metrics_summary.json``)."""
    folder = over_folder(run, shards)
    summary = score_checkpoint(lambda: _checkpoint(run), shards, split, folder, steps, progress)
    store = folder / "bev_store"
    if not (store / "meta.json").exists():
        device = resolve_device("auto")
        model, cfg = load_model(_checkpoint(run), device)
        _extract_store(model, cfg, open_reader(shards), run, store, device, progress)
        steps.extracted += 1
    return store, summary


def predict_split(
    model, cfg: DetConfig, reader, shards: str, split: str, device, path: Path, progress: bool, tta=None
) -> None:
    """Write the predictions of ``model`` (``cfg`` its checkpoint's config) for every viewpoint of ``split`` of the
    build ``shards`` (opened as ``reader``) to ``path`` (atomically); ``tta``: :mod:`bsg.det.tta`."""
    keys = reader.keys(split=split)
    if not keys:
        raise InputError(f"--split {split}: no viewpoints in {shards}")
    ds = build_dataset(cfg, reader, keys, filter_to_range=False)
    loader = DataLoader(ds, cfg.train.batch_size, shuffle=False, collate_fn=collate)
    m = cfg.model
    write_predictions(predictions_table(predict(model, loader, device, m.topk, m.yaw_code, progress, tta)), path)


def score_checkpoint(
    checkpoint: Callable[[], Path], shards: str, split: str, folder: Path, steps: Steps, progress: bool = False
) -> dict:
    """Predict ``split`` of ``shards`` with a detector checkpoint into ``folder/predictions/<split>.parquet`` and
    evaluate it into ``folder/eval/<split>/`` (``m3d2 eval``), skipping what is complete; returns the evaluation's
    ``metrics_summary.json``. ``checkpoint()`` gives the checkpoint's path and is called only when predictions must
    be made (a copied folder with its evaluation scores without it)."""
    preds = folder / "predictions" / f"{split}.parquet"
    eval_dir = folder / "eval" / split
    if not _evaluated(eval_dir):
        if not preds.exists():
            device = resolve_device("auto")
            model, cfg = load_model(checkpoint(), device)
            predict_split(model, cfg, open_reader(shards), shards, split, device, preds, progress)
            steps.predicted += 1
        write_results(evaluate(shards, split, preds), eval_dir)
        steps.evaluated += 1
    return json.loads((eval_dir / SUMMARY_FILE).read_text())


def aabb_ground_truth(gt: GroundTruth) -> GroundTruth:
    """``gt`` with every box replaced by its enclosing axis-aligned box, the annotations the paper scores its AABB
    row on (its '*'); written canonically (``dx >= dy``), so the yaw is 0 or -pi/2."""
    return replace(gt, boxes=canonical_boxes(axis_aligned(gt.boxes)))


def _mean_or_none(values: list) -> float | None:
    """The mean of the values that are not None (a seed without a true positive has none); None if all are."""
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def _mean_per_class(per_seed: list[dict]) -> dict[str, dict]:
    """Per class: AP@0.25 / AP@0.50 averaged over the seeds, and the class's ground-truth count."""
    return {c: {"AP@0.25": float(np.mean([e["per_class"][c]["AP@0.25"] for e in per_seed])),
                "AP@0.50": float(np.mean([e["per_class"][c]["AP@0.50"] for e in per_seed])),
                "n_gt": first["n_gt"]}
            for c, first in per_seed[0]["per_class"].items()}  # fmt: skip


def run_table(
    table: str,
    base: DetConfig,
    shards: str,
    out: str | os.PathLike,
    *,
    depth_shards: str | None = None,
    seeds: int = 1,
    seeds_for: dict[str, int] | None = None,
    split: str = "val_unseen",
    only: tuple[str, ...] = (),
    tta: TestTimeAugment | None = None,
    progress: bool = False,
    echo: Callable[[str], None] = print,
) -> tuple[dict, Steps]:
    """Complete every run of ``table`` (variants named in ``only``, or all) under ``out`` and return the table
    (the content of ``<table>.json``) with the step counts. Each variant has ``seeds`` runs, or
    ``seeds_for[name]`` (e.g. a second seed for the best and the worst only). Variants with ``depth`` train on
    ``depth_shards``. An active ``tta`` scores the same runs with test-time augmentation (``<table>-<tag>.*``)."""
    if table not in TABLES:
        raise InputError(f"--table {table}: unknown (choose from {', '.join(TABLES)})")
    seeds_for = dict(seeds_for or {})
    check_selection(table, [v.name for v in TABLES[table]], only, "--variants", {"--seeds": seeds}, seeds_for)
    variants = [v for v in TABLES[table] if not only or v.name in only]
    if depth_shards is None and any(v.depth for v in variants):
        raise InputError(
            f"--table {table}: the bevdepth variant needs --depth-shards (a 'm3d2 build --with-depth' build)"
        )
    resolve_device(base.train.device, "train.device")  # before the first of many runs
    out, steps, rows = Path(out), Steps(), []
    digests: dict[str, str] = {}
    for i, v in enumerate(variants, 1):
        root = depth_shards if v.depth else shards
        digest = digests.setdefault(root, shards_digest(root))
        per_seed = []
        n_seeds = seeds_for.get(v.name, seeds)
        for cfg in variant_configs(base, v, n_seeds):
            run = out / "runs" / run_key(cfg, digest)
            summary = complete_run(cfg, root, run, split, steps, progress, tta)
            entry = {"seed": cfg.train.seed, "run": run.relative_to(out).as_posix()}
            entry |= {k: float(summary[k]) for k in METRICS}
            if "on_aabb_annotations" in summary:
                entry["on_aabb_annotations"] = {k: float(summary["on_aabb_annotations"][k]) for k in METRICS}
            entry["tp_errors"] = {k: summary["tp_errors"][k] for k in TP_METRICS}
            entry["per_class"] = _per_class(summary)
            entry["curve"] = learning_curve(run)
            per_seed.append(entry)
        stats = {k: mean_std([s[k] for s in per_seed]) for k in METRICS}
        row = {
            "name": v.name,
            "overrides": list(v.overrides),
            "shards": "depth" if v.depth else "shards",
            "seeds": [s["seed"] for s in per_seed],
            "runs": [s["run"] for s in per_seed],
            "mean": {k: m for k, (m, _) in stats.items()},
            "std": {k: s for k, (_, s) in stats.items()},
            "per_seed": per_seed,
            "per_class": _mean_per_class(per_seed),
            "tp_errors": {k: _mean_or_none([s["tp_errors"][k] for s in per_seed]) for k in TP_METRICS},
            "paper": v.paper,
        }
        if all("on_aabb_annotations" in e for e in per_seed):
            row["mean_on_aabb_annotations"] = {
                k: mean_std([e["on_aabb_annotations"][k] for e in per_seed])[0] for k in METRICS
            }
        rows.append(row)
        m = row["mean"]
        echo(f"[{i}/{len(variants)}] {table} {v.name}: mAP@0.25 {100 * m['mAP@0.25']:.2f} %  "
             f"mAP@0.50 {100 * m['mAP@0.50']:.2f} %  mAR@0.50 {100 * m['mAR@0.50']:.2f} %  "
             f"({n_seeds} seed{'s' if n_seeds > 1 else ''}, {', '.join(row['runs'])})")  # fmt: skip
    result = {
        "table": table,
        "split": split,
        "metrics": list(METRICS),
        "base_config": to_dict(base),
        "shards": {"path": provenance_path(shards, out), "manifest_sha256": shards_digest(shards)},
        "depth_shards": None if depth_shards is None else {"path": provenance_path(depth_shards, out),
                                                           "manifest_sha256": shards_digest(depth_shards)},
        "paper_note": "the paper's rows are real Matterport3D^2 at IoU 0.5; ours are this build's split",
        "tta": None if tta is None or not tta.active else {**asdict(tta), "tag": tta.tag, "about": tta.describe()},
        "tag": "" if tta is None else tta.tag,
        "variants": rows,
    }  # fmt: skip
    return result, steps


def markdown(result: dict) -> str:
    """The table as GitHub markdown, metrics in percent: our mean +- std per metric, the paper's IoU 0.5 row, the
    run folders, then the per-class AP."""
    head = ["variant", "overrides", "seeds", *METRICS, "paper mAP@0.50", "paper mAR@0.50", "runs"]
    lines = [f"# {result['table']} ({result['split']}, %)", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]  # fmt: skip
    if result.get("tta"):
        lines[1:1] = ["", f"Test-time augmentation: {result['tta']['about']} (`bsg.det.tta`)."]
    notes = []
    for r in result["variants"]:
        one = len(r["runs"]) == 1  # one seed has no spread: the value alone, not "± 0.00"
        ours = [f"{100 * r['mean'][k]:.2f}" + ("" if one else f" ± {100 * r['std'][k]:.2f}") for k in METRICS]
        p = r["paper"]
        paper = [f"{100 * p[k]:.1f}" if k in p else "—" for k in ("mAP@0.50", "mAR@0.50")]
        if p.get("note"):
            paper = [x + "*" for x in paper]
            notes.append(f"\\* {r['name']}: {p['note']}.")
        if "mean_on_aabb_annotations" in r:
            a = r["mean_on_aabb_annotations"]
            notes.append(f"{r['name']} scored on AABB annotations (as the paper's '*'): "
                         f"mAP@0.50 {100 * a['mAP@0.50']:.2f} %, mAR@0.50 {100 * a['mAR@0.50']:.2f} %.")  # fmt: skip
        cells = [r["name"], " ".join(f"`{o}`" for o in r["overrides"]), str(len(r["seeds"])), *ours, *paper,
                 ", ".join(r["runs"])]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    sources = sorted({r["paper"]["source"] for r in result["variants"] if r["paper"]})
    lines += ["", f"Paper: {'; '.join(sources)}; {result['paper_note']}.", *notes]
    with_tp = [r for r in result["variants"] if r.get("tp_errors")]
    if with_tp:
        lines += ["", f"True-positive errors (`m3d2 eval`, nuScenes-style: predictions within {TP_DISTANCE:g} m of a "
                  "box of their class; mean over seeds; a random yaw gives mAOE 45 deg):", "",
                  "| variant | mATE (m) | mASE | mAOE (deg) |", "|---|---|---|---|"]  # fmt: skip
    for r in with_tp:
        t = r["tp_errors"]
        cells = ["—" if t[k] is None else f"{t[k] * (180 / np.pi if k == 'mAOE' else 1):.3f}" for k in TP_METRICS]
        lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    rows = [r for r in result["variants"] if r.get("per_class")]
    if rows:
        lines += ["", "Per-class AP@0.25 / AP@0.50 (%, mean over seeds):", "",
                  "| class | GT | " + " | ".join(r["name"] for r in rows) + " |", "|" + "---|" * (2 + len(rows))]
        for c, first in rows[0]["per_class"].items():
            aps = [r["per_class"][c] for r in rows]
            cells = [f"{100 * ap['AP@0.25']:.2f} / {100 * ap['AP@0.50']:.2f}" for ap in aps]
            lines.append(f"| {c} | {first['n_gt']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(result: dict, path: str | os.PathLike) -> None:
    """Bar chart: our mean mAP / mAR @0.50 with std error bars, the paper's value (hatched) beside each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["variants"]
    x = np.arange(len(rows))
    fig, (ax, cax) = plt.subplots(1, 2, figsize=(5.8 + 1.6 * len(rows), 3.6), width_ratios=(1.8 + 1.6 * len(rows), 4))
    w = 0.2
    for j, (k, colour) in enumerate((("mAP@0.50", "tab:blue"), ("mAR@0.50", "tab:orange"))):
        ours = [r["mean"][k] for r in rows]
        err = [r["std"][k] for r in rows]
        paper = [r["paper"].get(k, np.nan) for r in rows]
        ax.bar(x + (2 * j - 1.5) * w, ours, w, yerr=err, capsize=3, color=colour, label=f"ours {k}")
        ax.bar(x + (2 * j - 0.5) * w, paper, w, color="white", edgecolor=colour, hatch="//", label=f"paper {k}")
    ax.set_xticks(x, [r["name"] for r in rows])
    ax.set_ylim(0, 1)
    ax.set_title(f"{result['table']} ({result['split']})")
    ax.legend(fontsize=7, ncol=2)
    for i, r in enumerate(rows):  # learning curves: validation mAP@0.25 of every seed
        for j, e in enumerate(r.get("per_seed", [])):
            curve = np.asarray(e.get("curve") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
            cax.plot(curve[:, 0], curve[:, 1], "o-", ms=3, color=f"C{i}", alpha=1.0 if j == 0 else 0.5,
                     label=r["name"] if j == 0 else None)  # fmt: skip
    cax.set_xlabel("step")
    cax.set_ylabel("validation mAP@0.25")
    cax.set_title("learning curves")
    cax.legend(fontsize=7)
    fig.tight_layout()
    with open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=100)
    plt.close(fig)


def write_table(result: dict, out: str | os.PathLike) -> list[Path]:
    """Write ``<table>.json``, ``<table>.md`` and ``<table>.png`` into ``out``; returns the paths."""
    return write_table_files(result, out, markdown, plot)


def export_table(result: dict, paths: list[Path], out: str | os.PathLike, dest: str | os.PathLike) -> list[str]:
    """Copy a written table (``paths``) into ``dest`` and add the record of every run it names to
    ``dest/records.tar.gz`` (:mod:`bsg.experiments.records`: config, ``run.json``, ``log.jsonl``, ``eval/``; no
    checkpoints, predictions or BEV store), as ``bsg ablate --export`` does; restored into a table folder, the table
    is rebuilt from them without training (:func:`complete_run`). Returns the run folders recorded."""
    return export(paths, out, dest, [run for v in result["variants"] for run in v["runs"]])


__all__ = [
    "METRICS",
    "TABLES",
    "Variant",
    "Steps",
    "shards_digest",
    "run_key",
    "variant_configs",
    "complete_run",
    "predict_split",
    "score_checkpoint",
    "run_table",
    "markdown",
    "plot",
    "write_table",
    "export_table",
]
