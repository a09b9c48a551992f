"""``bsg show-episode``: a top-down picture of a scan's nav graph with the reference and a predicted path (PNG).

World x to the right, world y up (metres); grey nodes and edges are the nav graph, blue the reference path,
red the prediction, a green triangle the start, a gold star the goal (REVERIE: every goal viewpoint is ringed).
"""

from __future__ import annotations

import argparse
import io
import os
import textwrap
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from bsg.nav.data import Episode, add_task_arguments, get_spec, load_episodes
from bsg.nav.evaluate import score_prediction
from bsg.nav.graph import ScanGraph
from bsg.nav.submission import read_submission
from bsg.nav.world import NavWorld
from m3d2.errors import InputError
from m3d2.io.atomic import write_bytes_atomic


def _draw_path(ax, xy: np.ndarray, color: str, label: str, offset: float) -> None:
    pts = xy + offset
    ax.plot(pts[:, 0], pts[:, 1], "-", color=color, lw=2.2, alpha=0.85, label=label, zorder=3)
    for a, b in zip(pts[:-1], pts[1:]):
        if np.any(a != b):
            ax.annotate("", xy=b, xytext=a, zorder=4,
                        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.6, "shrinkA": 4, "shrinkB": 4})


def draw_episode(graph: ScanGraph, episode: Episode, predicted: Sequence[str] | None = None,
                 scores: dict[str, float] | None = None) -> bytes:
    """PNG bytes of the episode picture (deterministic for the same inputs and matplotlib version)."""
    xy = graph.positions[:, :2]
    fig = Figure(figsize=(7, 7), dpi=110)
    FigureCanvasAgg(fig)  # the Agg canvas, without pyplot's global state
    ax = fig.add_subplot()
    src = np.repeat(np.arange(len(graph)), np.diff(graph.nbr_ptr))
    for i, j in zip(src.tolist(), graph.nbr_idx.tolist()):
        if i < j:
            ax.plot(xy[[i, j], 0], xy[[i, j], 1], "-", color="0.8", lw=1, zorder=1)
    ax.scatter(xy[:, 0], xy[:, 1], s=18, color="0.55", zorder=2)
    ref = np.array(graph.indices(episode.path))
    _draw_path(ax, xy[ref], "tab:blue", "reference", 0.0)
    if predicted:
        _draw_path(ax, xy[np.array(graph.indices(predicted))], "tab:red", "predicted", 0.06)
    goals = [graph.index[v] for v in sorted(episode.goal_viewpoints) if v in graph.index]
    if goals:
        ax.scatter(xy[goals, 0], xy[goals, 1], s=160, facecolors="none", edgecolors="gold", lw=2, zorder=5,
                   label="goal viewpoints")
    ax.scatter(*xy[ref[0]], marker="^", s=180, color="tab:green", zorder=6, label="start")
    if episode.has_goal:
        ax.scatter(*xy[ref[-1]], marker="*", s=260, color="gold", edgecolors="k", zorder=6, label="goal")
    lines = textwrap.wrap(episode.instruction, 90)
    text = "\n".join(lines[:3]) + (" ..." if len(lines) > 3 else "")
    title = f"{episode.scan}  {episode.instr_id}\n{text}"
    if scores:
        title += "\n" + score_line(scores)
    ax.set_title(title, fontsize=8)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


LENGTHS = ("ne", "tl")  # metres; every other score is a rate
SHOWN = {"ne": "NE", "tl": "TL", "sr": "SR", "spl": "SPL", "ndtw": "nDTW", "rgs": "RGS"}


def score_line(scores: dict[str, float]) -> str:
    """The scores of one episode as the terminal tables show them (the units rule: tables and pictures in
    percent, JSON in fractions): lengths in metres, rates in percent, e.g. ``NE 5.63 m  SR 30.0 %``."""
    cells = []
    for key, name in SHOWN.items():
        if key in scores:
            v = scores[key]
            cells.append(f"{name} {v:.2f} m" if key in LENGTHS else f"{name} {100 * v:.1f} %")
    return "  ".join(cells)


def show_episode(data: str | os.PathLike, dataset: str, split: str, instr_id: str, out: str | os.PathLike,
                 preds: str | os.PathLike | None = None) -> None:
    """Draw one instruction of a split (optionally with its predicted trajectory from a submission) to ``out``."""
    spec = get_spec(dataset)
    world = NavWorld(data)
    episodes = {ep.instr_id: ep for ep in load_episodes(world, dataset, split)}
    if instr_id not in episodes:
        raise InputError(f"instruction '{instr_id}' is not in {world.paths.task(spec.file_prefix, split).name}")
    ep = episodes[instr_id]
    predicted, scores = None, None
    if preds:
        found = [p for p in read_submission(preds, objects=spec.object_goal) if p.instr_id == instr_id]
        if not found:
            raise InputError(f"{preds}: no trajectory for instruction '{instr_id}'")
        predicted = found[0].viewpoints
        if ep.has_goal:
            scores = score_prediction(world, ep, found[0], objects=spec.object_goal, source=preds)
    write_bytes_atomic(out, draw_episode(world.graph(ep.scan), ep, predicted, scores))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_task_arguments(parser)
    parser.add_argument("--instr-id", required=True, help="instruction id, e.g. 4332_1 (REVERIE: 4332_18_1)")
    parser.add_argument("--preds", help="submission JSON whose trajectory for this instruction is drawn")
    parser.add_argument("-o", "--out", required=True, help="PNG to write")


def run(args: argparse.Namespace) -> int:
    show_episode(args.data, args.dataset, args.split, args.instr_id, args.out, args.preds)
    print(f"wrote {args.out}")
    return 0
