"""``bsg eval-nav``: score a submission against a split with the official semantics.

Rules (those of the official evaluators): every instruction of the split must be present (an unknown or repeated
instruction id is an error too); a trajectory starts at the start viewpoint; consecutive distinct viewpoints are
joined by a nav-graph edge (a jump is an error naming the instruction and both viewpoints). Consecutive repeats
(turning in place) are collapsed before nDTW / CLS, whose official code assumes a walk of distinct edges.
Averages are over instructions; rates are fractions, lengths metres.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence

from tqdm import tqdm

from bsg.nav.data import Episode, add_task_arguments, get_spec, load_references, path_groups
from bsg.nav.metrics import MARGIN, collapse_repeats, grounding, score_path
from bsg.nav.submission import Prediction, read_submission
from bsg.nav.world import NavWorld
from m3d2.errors import FormatError, InputError
from m3d2.io.atomic import write_text_atomic

PATH_KEYS = ("ne", "sr", "osr", "spl", "tl", "ndtw", "sdtw", "cls")
OBJECT_KEYS = ("rgs", "rgspl")
_LABELS = {"ne": "NE (m)", "tl": "TL (m)", "sr": "SR", "osr": "OSR", "spl": "SPL", "ndtw": "nDTW", "sdtw": "SDTW",
           "cls": "CLS", "rgs": "RGS", "rgspl": "RGSPL"}
_LENGTHS = ("ne", "tl")


def score_prediction(world: NavWorld, episode: Episode, pred: Prediction, *, objects: bool = False,
                     source: str | os.PathLike = "<submission>") -> dict[str, float]:
    """Metrics of one trajectory (see :func:`bsg.nav.metrics.score_path`), after checking it is a valid walk."""
    if not episode.has_goal:
        raise InputError(f"instruction {episode.instr_id}: the split has no reference paths (test split?)")
    graph = world.graph(episode.scan)
    where = f"trajectory (instr_id {episode.instr_id})"
    vps = pred.viewpoints
    if vps[0] != episode.start:
        raise FormatError(source, None, where, f"to start at the start viewpoint {episode.start}", vps[0])
    for k, vp in enumerate(vps):
        if vp not in graph.index:
            raise FormatError(source, None, f"{where}[{k}]", f"a viewpoint of scan {episode.scan}", vp)
    path = collapse_repeats(graph.indices(vps))
    for a, b in zip(path[:-1], path[1:]):
        if not graph.has_edge(a, b):
            raise FormatError(source, None, where, "consecutive viewpoints joined by a nav-graph edge",
                              f"a jump from {graph.ids[a]} to {graph.ids[b]}")
    ref = graph.indices(episode.path)
    goal_set = {graph.index[v] for v in episode.goal_viewpoints if v in graph.index} if objects else None
    scores = score_path(graph.dist, path, ref, goal_set, MARGIN)
    if objects:
        scores.update(grounding(pred.pred_obj_id, episode.obj_id, float(graph.dist[ref[0], ref[-1]]), scores["tl"]))
    return scores


def evaluate(world: NavWorld, episodes: Sequence[Episode], predictions: Sequence[Prediction], *,
             objects: bool = False, source: str | os.PathLike = "<submission>",
             split_name: str = "the split") -> tuple[dict[str, float], list[dict]]:
    """Score ``predictions`` against ``episodes``: (mean metrics, per-instruction rows in episode order)."""
    by_id = {p.instr_id: p for p in predictions}
    known = {ep.instr_id for ep in episodes}
    for i, p in enumerate(predictions):
        if p.instr_id not in known:
            raise FormatError(source, None, f"[{i}].instr_id", f"an instruction of {split_name}", p.instr_id)
    missing = [ep.instr_id for ep in episodes if ep.instr_id not in by_id]
    if missing:
        raise FormatError(source, None, "instr_id",
                          f"every instruction of {split_name} ({len(missing)} of {len(episodes)} missing, "
                          f"first {', '.join(missing[:3])})")
    rows = []
    for ep in tqdm(episodes, desc="eval-nav", unit="instr", disable=None, leave=False):
        rows.append({"instr_id": ep.instr_id,
                     **score_prediction(world, ep, by_id[ep.instr_id], objects=objects, source=source)})
    keys = PATH_KEYS + (OBJECT_KEYS if objects else ())
    summary = {k: float(sum(r[k] for r in rows) / len(rows)) for k in keys} if rows else {k: 0.0 for k in keys}
    return summary, rows


def walk_agreement(episodes: Sequence[Episode], predictions: Sequence[Prediction]) -> dict[str, float]:
    """How alike an agent walks the instructions of one path (a diagnostic beside the official metrics): over the
    paths with two or more instructions (:func:`~bsg.nav.data.path_groups`), the share whose trajectories visit the
    same viewpoints in the same order (turns in place collapsed), and the share whose first move goes to the same
    viewpoint. An agent that ignores the words walks every instruction of a path alike from its common start."""
    by_id = {p.instr_id: p for p in predictions}
    same = first = n = 0
    for members in path_groups(episodes).values():
        if len(members) < 2:
            continue
        walks = [tuple(collapse_repeats(by_id[episodes[i].instr_id].viewpoints)) for i in members]
        n += 1
        same += len(set(walks)) == 1
        first += len({w[1] if len(w) > 1 else None for w in walks}) == 1
    return {"paths": n, "same_walk": same / n if n else 0.0, "same_first_move": first / n if n else 0.0}


def format_table(rows: Sequence[tuple[str, dict[str, float]]], first: str = "agent") -> str:
    """A Markdown table of summaries: lengths in metres, rates in percent (2 decimals)."""
    keys = [k for k in PATH_KEYS + OBJECT_KEYS if all(k in s for _, s in rows)]
    order = [k for k in ("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls", "rgs", "rgspl") if k in keys]
    lines = ["| " + " | ".join([first] + [_LABELS[k] for k in order]) + " |",
             "|" + "---|" * (len(order) + 1)]
    for name, s in rows:
        cells = [f"{s[k]:.2f}" if k in _LENGTHS else f"{100 * s[k]:.2f}" for k in order]
        lines.append("| " + " | ".join([name] + cells) + " |")
    return "\n".join(lines)


def load_submission(data: str | os.PathLike, dataset: str, split: str,
                    preds: str | os.PathLike) -> tuple[NavWorld, list[Episode], list[Prediction]]:
    """The world, the split's reference paths (``answers/`` for a hidden split, see
    :func:`~bsg.nav.data.load_references`) and the submission file's predictions."""
    spec = get_spec(dataset)
    world = NavWorld(data)
    episodes = load_references(world, dataset, split)
    if not all(ep.has_goal for ep in episodes):
        raise InputError(
            f"{world.paths.task(spec.file_prefix, split)}: the {split} split hides its reference paths (start "
            f"viewpoints only) and {world.paths.answer(spec.file_prefix, split)} does not exist: a procedural world "
            "gets it from 'm3d2 synth'; the official test split is scored by its leaderboard"
        )
    return world, episodes, read_submission(preds, objects=spec.object_goal)


def evaluate_file(data: str | os.PathLike, dataset: str, split: str,
                  preds: str | os.PathLike) -> tuple[dict[str, float], list[dict]]:
    """Load the world, the split's reference paths and the submission file (:func:`load_submission`), score it."""
    spec = get_spec(dataset)
    world, episodes, predictions = load_submission(data, dataset, split, preds)
    return evaluate(world, episodes, predictions, objects=spec.object_goal, source=preds,
                    split_name=world.paths.task(spec.file_prefix, split).name)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_task_arguments(parser)
    parser.add_argument("--preds", required=True, help="submission JSON (official format)")
    parser.add_argument("--out", help="write the mean metrics as JSON (rates as fractions, lengths in metres)")
    parser.add_argument("--details", help="write per-instruction metrics and the evaluation settings as JSON")
    parser.add_argument("--agreement", action="store_true",
                        help="also print how alike the instructions of one path are walked (bsg.nav.evaluate."
                             "walk_agreement; not an official metric: --out stays the official metrics)")


def run(args: argparse.Namespace) -> int:
    spec = get_spec(args.dataset)
    world, episodes, predictions = load_submission(args.data, args.dataset, args.split, args.preds)
    summary, rows = evaluate(world, episodes, predictions, objects=spec.object_goal, source=args.preds,
                             split_name=world.paths.task(spec.file_prefix, args.split).name)
    print(f"{args.dataset} {args.split}: {len(rows)} instructions, {args.preds}")
    print(format_table([(args.dataset, summary)], first="dataset"))
    agreement = walk_agreement(episodes, predictions) if args.agreement else None
    if agreement is not None:
        print(f"paths with 2+ instructions: {agreement['paths']}; walked alike: {100 * agreement['same_walk']:.1f} %, "
              f"same first move: {100 * agreement['same_first_move']:.1f} %")
    if args.out:
        write_text_atomic(args.out, json.dumps(summary, indent=2) + "\n")
    if args.details:
        config = {"dataset": args.dataset, "split": args.split, "data": str(args.data), "preds": str(args.preds),
                  "margin_m": MARGIN}
        extra = {"agreement": agreement} if agreement is not None else {}
        write_text_atomic(args.details, json.dumps({"config": config, "summary": summary, **extra, "items": rows},
                                                   indent=1) + "\n")
    return 0
