"""The learning curve of a run: train loss and validation mAP / mAR at IoU 0.25 and 0.50 against the step.

Reads the run's ``log.jsonl`` (written by :mod:`bsg.det.engine`: training lines carry ``loss``, validation lines
``val/mAP@0.25`` ...) and draws one PNG with two panels sharing the step axis.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

from m3d2.io.atomic import write_bytes_atomic

VAL_CURVES = (
    ("mAP@0.25", "-", "tab:blue"),
    ("mAR@0.25", "--", "tab:blue"),
    ("mAP@0.50", "-", "tab:orange"),
    ("mAR@0.50", "--", "tab:orange"),
)


def read_log(path: str | os.PathLike) -> tuple[list[dict], list[dict]]:
    """(training records, validation records) of a ``log.jsonl``, in file order."""
    records = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return [r for r in records if "loss" in r], [r for r in records if "val/loss" in r]


def plot_learning_curve(log_path: str | os.PathLike, out_png: str | os.PathLike, title: str | None = None) -> None:
    """Write ``out_png``: top, the weighted train loss (and the validation loss); bottom, validation mAP / mAR
    at 0.25 and 0.50 in percent (the shipped ``m3d2 eval`` config). The x axis is the optimiser step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train, val = read_log(log_path)
    fig, (ax_loss, ax_map) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax_loss.plot([r["step"] for r in train], [r["loss"] for r in train], color="tab:gray", label="train loss")
    if val:
        ax_loss.plot([r["step"] for r in val], [r["val/loss"] for r in val], "o-", color="tab:red", label="val loss")
    ax_loss.set_ylabel("loss (weighted, all layers)")
    ax_loss.legend(loc="upper right")
    ax_loss.grid(alpha=0.3)
    for name, style, color in VAL_CURVES:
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
