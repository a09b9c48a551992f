"""A table's files: ``<table>.md`` (:func:`markdown`), ``<table>.png`` (:func:`plot`), ``<table>.json`` (the result
itself, :func:`write_table`), and the records of its runs small enough to commit (:func:`export_records`)."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from bsg.experiments.plan import BEV_STORES, CURVE_METRICS, LABELS, NAV_DET_METRICS
from bsg.experiments.records import export
from bsg.runtime.curve import FLAT_FRACTION, has_flattened
from bsg.runtime.run import write_table_files
from m3d2.errors import InputError
from m3d2.io.atomic import write_bytes_atomic


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.2f}"


def _per_seed(row: dict) -> str:
    """Each seed's SR (percent) and trajectory length (metres): a seed that has not yet learnt to stop walks to the
    action budget (long TL), which a mean ± std hides."""
    parts = []
    for e in row.get("per_seed", []):
        s = e.get("summary", {})
        parts.append(f"{100 * e['metrics']['sr']:.1f} / {s['tl']:.1f}" if "tl" in s else "—")
    return ", ".join(parts) or "—"


def _steps(row: dict) -> str:
    """Each seed's optimiser steps and the step of its selected checkpoint: under a time budget (``max_minutes``)
    they depend on the CPU, so runs of two machines compare at these steps, not at their minutes."""
    parts = [f"{e['steps']} ({e.get('best_step') or '-'})" for e in row.get("per_seed", []) if e.get("steps")]
    return ", ".join(parts) or "—"


def flattened(entry: dict) -> bool:
    """Whether a seed's run has flattened (:func:`bsg.runtime.curve.has_flattened`); a seed without the record of
    its steps counts as flattened (nothing to say)."""
    return has_flattened(entry.get("best_step"), entry.get("steps") or 0)


def markdown(result: dict) -> str:
    """The table as GitHub markdown: our mean ± std per metric (percent), the paper's row, the run folders."""
    metrics, det = result["metrics"], result.get("det_metrics") or []
    paper_keys = [k for k in metrics if any(k in r["paper"] for r in result["rows"])]
    paper_det = [k for k in det if k.endswith("0.50") and any(k in r["paper"].get("det", {}) for r in result["rows"])]
    nav_det = any("det_nav_mean" in r for r in result["rows"])  # --det-shards: the detectors on the navigation world
    head = [
        "row",
        "overrides",
        "seeds",
        *(LABELS[k] for k in metrics),
        *det,
        *(["detector on the navigation world: " + " / ".join(NAV_DET_METRICS)] if nav_det else []),
        *(f"paper {LABELS[k]}" for k in paper_keys),
        *(f"paper {k}" for k in paper_det),
        "seeds' SR / TL (m)",
        "seeds' steps (best)",
        "runs",
    ]
    lines = [
        f"# {result['table']}: {result['dataset']} {result['split']}{_shuffled_note(result)} ({result['source']})",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    notes = []
    for r in result["rows"]:
        one = len(r["seeds"]) == 1  # one seed has no spread: the value alone, not "± 0.00"

        def cell(mean, std, one=one):
            return f"{100 * mean:.2f}" if one else f"{100 * mean:.2f} ± {100 * std:.2f}"

        ours = [cell(r["mean"][k], r["std"][k]) for k in metrics]
        one_det = len(r.get("det_runs", [])) == 1  # one detector read by every seed: its value, no spread
        dets = [cell(r["det_mean"][k], r["det_std"][k], one_det) for k in det] if "det_mean" in r else ["—"] * len(det)
        if nav_det:
            dets.append(
                " / ".join(cell(r["det_nav_mean"][k], r["det_nav_std"][k], one_det) for k in NAV_DET_METRICS)
                if "det_nav_mean" in r
                else "—"
            )
        paper = [_pct(r["paper"].get(k)) for k in paper_keys]
        paper += [_pct(r["paper"].get("det", {}).get(k)) for k in paper_det]
        overrides = [*r["overrides"], *r.get("det_overrides", [])]
        cells = [
            r["name"].replace("|", "\\|"),
            " ".join(f"`{o}`" for o in overrides) or "(base)",
            str(len(r["seeds"])),
            *ours,
            *dets,
            *paper,
            _per_seed(r),
            _steps(r),
            ", ".join(dict.fromkeys(r["runs"])),
        ]
        lines.append("| " + " | ".join(cells) + " |")
        if r.get("note"):
            notes.append(f"- {r['name']}: {r['note']}.")
    rising = [f"{r['name']} seed {seed} ({e['best_step']} of {e['steps']})" for r in result["rows"]
              for seed, e in zip(r["seeds"], r["per_seed"]) if not flattened(e)]  # fmt: skip
    if rising:
        notes.append(
            f"- still rising (the selected checkpoint in the last {100 - round(100 * FLAT_FRACTION)} % of the run): "
            f"{', '.join(rising)}; a longer `train.max_steps` grows these runs, and `train.until_flat` grows each "
            "to its plateau."
        )
    adopted = [e["run"] for r in result["rows"] for e in r["per_seed"] if "adopted_from" in e]
    if adopted:
        notes.append(
            f"- adopted (`--adopt`): {', '.join(dict.fromkeys(adopted))}, records trained on a world and "
            "stores of the same identities with other bytes (another CPU); their ablate.json names the original key."
        )
    if nav_det:
        notes.insert(
            0,
            f"- Detectors trained on `{result['det_shards']}`: the detection columns score them on its "
            f"{result['split']}, the navigation-world column on the {result['split']} of `{result['shards']}`, "
            "over which their BEV stores (what the navigator reads) were extracted.",
        )
    lines += [
        "",
        f"Percent; mean ± sample std over seeds (one seed: its value). Paper: {result['source']}; "
        f"{result['paper_note']}.",
        *notes,
    ]
    return "\n".join(lines) + "\n"


def plot(result: dict, path: str | os.PathLike) -> None:
    """Bar charts, one per metric: our mean with std error bars and each seed as a dot, the paper's value (hatched)
    beside each row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    panels = [
        (
            k,
            LABELS[k],
            [r["mean"][k] for r in rows],
            [r["std"][k] for r in rows],
            [r["paper"].get(k, np.nan) for r in rows],
            [[e["metrics"][k] for e in r.get("per_seed", [])] for r in rows],
        )
        for k in result["metrics"]
    ]
    shown = ("mAP@0.25", "mAP@0.50") if result["table"] == BEV_STORES else ("mAP@0.50", "mAR@0.50")  # paper: IoU 0.5
    for k in result.get("det_metrics") or []:
        if k in shown and all("det_mean" in r for r in rows):
            panels.append(
                (
                    k,
                    k,
                    [r["det_mean"][k] for r in rows],
                    [r["det_std"][k] for r in rows],
                    [r["paper"].get("det", {}).get(k, np.nan) for r in rows],
                    [[d[k] for d in {e["det_run"]: e["det"] for e in r["per_seed"]}.values()] for r in rows],
                )
            )
    x = np.arange(len(rows))
    fig, axes = plt.subplots(1, len(panels), figsize=(1.2 + (0.9 * len(rows) + 0.6) * len(panels), 3.8), squeeze=False)
    w = 0.38
    for ax, (_, label, ours, err, paper, seeds) in zip(axes[0], panels):
        ax.bar(
            x - w / 2, 100 * np.asarray(ours), w, yerr=100 * np.asarray(err), capsize=3, color="tab:blue", label="ours"
        )
        for i, vals in enumerate(seeds):  # each seed (or distinct detector run) as a dot on its bar
            ax.plot(np.full(len(vals), x[i] - w / 4), 100 * np.asarray(vals), "o", ms=3, color="black", zorder=3,
                    label="seeds" if i == 0 and ax is axes[0][0] else None)  # fmt: skip
        ax.bar(
            x + w / 2,
            100 * np.asarray(paper, dtype=float),
            w,
            color="white",
            edgecolor="tab:gray",
            hatch="//",
            label="paper",
        )
        ax.set_xticks(x, [r["name"] for r in rows], rotation=30, ha="right", fontsize=7)
        ax.set_ylim(0, 100)
        ax.set_title(f"{label} (%)", fontsize=9)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{result['table']}: {result['dataset']} {result['split']}{_shuffled_note(result)}", fontsize=10)
    fig.tight_layout()
    with open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=100)
    plt.close(fig)


def _shuffled_note(result: dict) -> str:
    return ", instructions shuffled (vision-only probe)" if result.get("instruction_mode", "given") != "given" else ""


def write_table(result: dict, out: str | os.PathLike) -> list[Path]:
    """Write ``<table>.json``, ``<table>.md`` and ``<table>.png`` into ``out``; returns the paths."""
    return write_table_files(result, out, markdown, plot)


def export_records(result: dict, paths: list[Path], out: str | os.PathLike, dest: str | os.PathLike) -> list[str]:
    """Copy a written table (``paths``) into ``dest`` and add the record of every run it names to
    ``dest/records.tar.gz`` (:mod:`bsg.experiments.records`): each navigator and pretraining run's top-level files but
    its checkpoints (``*.pt``), and its ``eval/``, under the table folder's paths. Small enough to commit, and
    restored into a table folder (``bsg ablate --restore``) the runs count as finished (their keys are
    content-addressed), so the same ``ablate`` command on another machine trains only what is missing. Detector runs
    are left out: the BEV store a navigator row reads is made from the detector's checkpoint, so a fresh machine
    trains them again either way; a given store's detection scores (``bev-stores``) are kept, so the table is
    rebuilt without its checkpoint. Returns the run folders recorded, relative to ``dest``."""
    folders = set()
    for row in result["rows"]:
        for e in row["per_seed"]:
            folders.update(e[k] for k in ("run", "pretrain_run") if e.get(k))
            if row["bev"] == "store" and e.get("det_run"):  # a given store's detection scores (its eval/)
                folders.add(e["det_run"])
    return export(paths, out, dest, sorted(folders))


def curve_series(result: dict, rows: tuple[str, ...] = (), label: str = "") -> list[dict]:
    """The learning curves of a table's rows (those named in ``rows``, else all) for :func:`plot_curves`: per row
    its name (``label`` prefixed), every seed's ``curve`` (``[step, sr, spl]``, from ``<table>.json``) and the
    episodes per step (the base config's batch size)."""
    batch = int(result.get("base_config", {}).get("train", {}).get("batch_size", 1))
    out = []
    for row in result["rows"]:
        if rows and row["name"] not in rows:
            continue
        curves = [e["curve"] for e in row.get("per_seed", []) if e.get("curve")]
        if not curves:
            raise InputError(f"{result['table']} {row['name']!r}: no learning curves (rebuilt from records without "
                             "log.jsonl?)")  # fmt: skip
        out.append({"name": f"{label}{row['name']}", "curves": curves, "episodes_per_step": batch})
    return out


def plot_curves(series: list[dict], path: str | os.PathLike, metric: str = "sr", title: str = "") -> None:
    """One panel: the validation ``metric`` (percent) against training episodes, per series the mean over its seeds
    (a line) with the spread (mean ± sample std, shaded) at the steps every seed validated, each seed a thin line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    column = 1 + CURVE_METRICS.index(metric)
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for i, s in enumerate(series):
        colour = f"C{i}"
        per_seed = [{int(p[0]): 100 * p[column] for p in c} for c in s["curves"]]
        steps = sorted(set.intersection(*(set(c) for c in per_seed)))
        for c in per_seed:
            xs = sorted(c)
            ax.plot([x * s["episodes_per_step"] for x in xs], [c[x] for x in xs], color=colour, lw=0.6, alpha=0.35)
        if not steps:
            continue
        values = np.array([[c[x] for x in steps] for c in per_seed])
        mean = values.mean(axis=0)
        std = values.std(axis=0, ddof=1) if len(values) > 1 else np.zeros_like(mean)
        x = np.asarray(steps) * s["episodes_per_step"]
        seeds = f"{len(values)} seed{'s' if len(values) > 1 else ''}"
        ax.plot(x, mean, color=colour, lw=2.0, label=f"{s['name']} ({seeds})")
        ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.18, lw=0)
    ax.set_xlabel("training episodes")
    ax.set_ylabel(f"val {LABELS.get(metric, metric)} (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())
