"""Presentation of an :class:`EvalResult`: the terminal table and precision-recall curve PNGs."""

from __future__ import annotations

import io
import math
import os
from pathlib import Path

import numpy as np

from m3d2.eval.config import threshold_key
from m3d2.eval.data_classes import ClassMetrics, EvalResult, ThresholdMetrics
from m3d2.io.atomic import write_bytes_atomic


def format_table(result: EvalResult) -> str:
    """Per class AP/AR at each threshold (in %), counts of ground truth and predictions, then the means."""
    keys = [threshold_key(t) for t in result.config.iou_thresholds]
    header = ["class", "n_gt", "n_pred"] + [f"{m}@{k}" for k in keys for m in ("AP", "AR")]
    rows = []
    for c in result.classes:
        if c.evaluated:
            metrics = [f"{100 * v:.2f}" for m in c.by_threshold for v in (m.ap, m.ar)]
        else:
            metrics = ["-"] * (2 * len(keys))
        rows.append([c.name, str(c.n_gt), str(c.n_pred), *metrics])
    means = [f"{100 * v:.2f}" for t in result.config.iou_thresholds for v in (result.mean_ap(t), result.mean_ar(t))]
    n_gt, n_pred = sum(c.n_gt for c in result.classes), sum(c.n_pred for c in result.classes)
    footer = ["mean", str(n_gt), str(n_pred), *means]
    widths = [max(len(r[i]) for r in [header, footer, *rows]) for i in range(len(header))]

    def line(cells):
        return "  ".join(cells[0].ljust(widths[0]) if i == 0 else cell.rjust(widths[i]) for i, cell in enumerate(cells))

    rule = "-" * len(line(header))
    out = [f"split {result.split}, config {result.config.name} v{result.config.version} (values in %)", line(header)]
    out += [rule, *[line(r) for r in rows], rule, line(footer)]
    if result.excluded_classes:
        out.append(f"excluded from the means (no ground truth): {', '.join(result.excluded_classes)}")
    if result.dropped:
        out.append("dropped prediction rows: " + ", ".join(f"{k} {v}" for k, v in result.dropped.items()))
    for side, counts in result.ignored.items():
        if counts:
            out.append(f"ignored {side} boxes of classes outside the config: {counts}")
    if result.tp_errors:
        t = result.tp_summary()
        n_tp = sum(e["n_tp"] for e in t["per_class"].values())

        def fmt(v, scale=1.0, unit=""):
            return "-" if v is None else f"{scale * v:.3f}{unit}"

        out.append(
            f"true-positive errors ({n_tp} predictions within {t['distance']:g} m of a box): mATE "
            f"{fmt(t['mATE'], unit=' m')}, mASE {fmt(t['mASE'])}, mAOE {fmt(t['mAOE'], 180 / np.pi, ' deg')}"
        )
    return "\n".join(out)


def _curve(m: ThresholdMetrics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw precision at the true positives and its monotone envelope, against recall."""
    recall = np.asarray(m.recall)
    precision = np.asarray(m.precision)
    envelope = np.maximum.accumulate(precision[::-1])[::-1] if len(precision) else precision
    return recall, precision, envelope


def panel_note(c: ClassMetrics, m: ThresholdMetrics) -> str | None:
    """What a class's PR panel says instead of a curve: None when there is a curve to draw, else why it is empty
    (no ground truth, or no true positive at this threshold with the counts behind it)."""
    if not c.evaluated:
        return "no ground truth"
    if m.n_tp == 0:
        return f"no true positive\n({c.n_pred} predictions, {c.n_gt} ground truth)"
    return None


def plot_pr_curves(result: EvalResult, out_dir: str | os.PathLike) -> list[Path]:
    """One grid figure per threshold, ``pr_curves_iou<t>.png``: per class the precision at each true positive
    (dots) and the envelope whose area is the AP (steps)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    paths = []
    n = len(result.classes)
    cols = min(n, 5)
    rows = math.ceil(n / cols)
    for t in result.config.iou_thresholds:
        fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.6 * rows), squeeze=False, sharex=True, sharey=True)
        for ax, c in zip(axes.flat, result.classes):
            m = c.at(t)
            note = panel_note(c, m)
            if note is not None:
                ax.text(0.5, 0.5, note, ha="center", va="center", fontsize=8, transform=ax.transAxes)
            if c.evaluated:
                recall, precision, envelope = _curve(m)
                y = np.r_[envelope[:1], envelope] if len(envelope) else [0.0]
                ax.step(np.r_[0.0, recall], y, where="pre", label="envelope (area = AP)")
                ax.plot(recall, precision, ".", markersize=2, label="precision at each TP")
                ax.set_title(f"{c.name}  AP {100 * m.ap:.1f}  AR {100 * m.ar:.1f}", fontsize=8)
            else:
                ax.set_title(c.name, fontsize=8)
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1.02)
            ax.set_xticks([0, 0.5, 1])
            ax.set_yticks([0, 0.5, 1])
            ax.tick_params(labelsize=7)
        legend = next((ax.get_legend_handles_labels() for ax in axes.flat if ax.get_legend_handles_labels()[0]), None)
        if legend:
            fig.legend(*legend, loc="lower right", fontsize=8)
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        mean = 100 * result.mean_ap(t)
        fig.suptitle(f"{result.split}: precision vs recall at 3D IoU > {threshold_key(t)} (mAP {mean:.2f})")
        fig.supxlabel("recall")
        fig.supylabel("precision")
        fig.subplots_adjust(left=0.06, right=0.98, bottom=0.1, top=0.88, hspace=0.45, wspace=0.12)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
        plt.close(fig)
        path = out_dir / f"pr_curves_iou{threshold_key(t)}.png"
        write_bytes_atomic(path, buf.getvalue())
        paths.append(path)
    return paths
