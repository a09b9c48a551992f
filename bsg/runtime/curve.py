"""The learning curve of a run: train loss and validation metrics (in percent) against the step.

Reads the run's ``log.jsonl`` (written by :class:`bsg.runtime.trainer.Trainer`: training lines carry ``loss``,
validation lines ``val/loss`` and ``val/<metric>``) and draws one PNG with two panels sharing the step axis. The
detector draws mAP / mAR at IoU 0.25 and 0.50 (:data:`DET_CURVES`), the navigator SR / SPL / OSR
(:data:`NAV_CURVES`).

A curve has *flattened* when the selected (best) checkpoint lies in the first :data:`FLAT_FRACTION` of the steps
trained (:func:`has_flattened`): the tables note the seeds that have not, and ``train.until_flat`` stops a run
there.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

from m3d2.io.atomic import write_bytes_atomic

DET_CURVES = (
    ("mAP@0.25", "-", "tab:blue"),
    ("mAR@0.25", "--", "tab:blue"),
    ("mAP@0.50", "-", "tab:orange"),
    ("mAR@0.50", "--", "tab:orange"),
)
NAV_CURVES = (("sr", "-", "tab:blue"), ("spl", "-", "tab:orange"), ("osr", "--", "tab:blue"),
              ("ndtw", ":", "tab:green"), ("rgs", "-", "tab:red"))
FLAT_FRACTION = 0.8  # a run has flattened when its selected checkpoint is at most this far through it


def has_flattened(best_step: int | None, steps: int) -> bool:
    """Whether a run of ``steps`` steps whose best validation came at ``best_step`` has flattened (none selected, or
    no steps: nothing rises)."""
    return not steps or best_step is None or best_step <= FLAT_FRACTION * steps


def read_log(path: str | os.PathLike) -> tuple[list[dict], list[dict]]:
    """(training records, validation records) of a ``log.jsonl``, in file order."""
    records = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return [r for r in records if "loss" in r], [r for r in records if any(k.startswith("val/") for k in r)]


def validation_curve(path: str | os.PathLike, metrics) -> list[list[float]]:
    """``[step, val/<m> for m in metrics]`` of every validation in a ``log.jsonl`` that has them all, by step (a step
    validated again after a resume keeps its last line)."""
    by_step = {}
    for r in read_log(path)[1]:
        if all(f"val/{m}" in r for m in metrics):
            by_step[int(r["step"])] = [int(r["step"]), *(float(r[f"val/{m}"]) for m in metrics)]
    return [by_step[s] for s in sorted(by_step)]


def plot_learning_curve(log_path: str | os.PathLike, out_png: str | os.PathLike, title: str | None = None,
                        curves=DET_CURVES) -> None:
    """Write ``out_png``: top, the weighted train loss (and the validation loss when logged); bottom, the
    validation ``curves`` ((metric, line style, colour), fractions drawn in percent). The x axis is the step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train, val = read_log(log_path)
    fig, (ax_loss, ax_map) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax_loss.plot([r["step"] for r in train], [r["loss"] for r in train], color="tab:gray", label="train loss")
    val_loss = [(r["step"], r["val/loss"]) for r in val if "val/loss" in r]
    if val_loss:
        ax_loss.plot(*zip(*val_loss), "o-", color="tab:red", label="val loss")
    ax_loss.set_ylabel("train loss (weighted total)")
    ax_loss.legend(loc="upper right")
    ax_loss.grid(alpha=0.3)
    for name, style, color in curves:
        points = [(r["step"], 100 * r[f"val/{name}"]) for r in val if f"val/{name}" in r]
        if points:
            ax_map.plot(*zip(*points), style, marker="o", color=color, label=f"val {name}")
    ax_map.set_xlabel("step")
    ax_map.set_ylabel("%")
    ax_map.grid(alpha=0.3)
    if ax_map.lines:
        ax_map.legend(loc="upper left")
    if train:
        minutes = train[-1].get("wall_s", 0.0) / 60
        fig.suptitle(title or f"{Path(log_path).parent.name}: {train[-1]['step']} steps, {minutes:.1f} min")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    write_bytes_atomic(out_png, buf.getvalue())
