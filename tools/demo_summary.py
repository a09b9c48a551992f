#!/usr/bin/env python3
"""The demo's last screen: baselines and trained models side by side, a one-line verdict per model, the pictures.

    tools/demo_summary.py DEMO        # prints the tables, writes DEMO/summary.json

Reads what ``tools/demo.sh`` wrote: the detector's and the no-image prior's ``m3d2 eval`` summaries
(``eval_det``, ``eval_prior``), the navigation metrics of the baselines and of the trained navigator (``nav/``), and
the two runs' ``run.json``. Only the standard library.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def _load(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        sys.exit(f"demo_summary: {path} is missing: run the demo (make demo) to the end first")
    except json.JSONDecodeError as e:
        sys.exit(f"demo_summary: {path}: not JSON ({e.msg}, line {e.lineno})")


def _pct(x: float) -> str:
    return f"{100 * x:6.2f}"


def detector(demo: Path) -> tuple[list[str], dict]:
    det, prior = _load(demo / "eval_det" / "metrics_summary.json"), _load(demo / "eval_prior" / "metrics_summary.json")
    run = _load(demo / "det" / "run.json") if (demo / "det" / "run.json").exists() else {}
    steps = f"{run['steps']} steps, {run['train_minutes']:.1f} min" if "steps" in run else "reused (DET_FROM)"
    rows = [("no-image prior (train class / position frequencies)", prior), (f"BEV detector ({steps})", det)]
    lines = [f"Detector, {det['split']} ({det['n_gt']} boxes)".ljust(58) + "mAP@0.25  mAR@0.25  mAP@0.50"]
    for name, m in rows:
        lines.append(f"  {name:<56}{_pct(m['mAP@0.25'])}    {_pct(m['mAR@0.25'])}    {_pct(m['mAP@0.50'])}")
    wins = det["mAP@0.25"] > prior["mAP@0.25"]
    lines.append(
        f"  verdict: the detector {'beats' if wins else 'does NOT beat'} the no-image prior "
        f"({100 * det['mAP@0.25']:.2f} vs {100 * prior['mAP@0.25']:.2f} mAP@0.25)"
        + ("" if wins else ": train longer (DET_ARGS=\"--set train.max_minutes=30\")")
    )
    return lines, {"detector": det["mAP@0.25"], "prior": prior["mAP@0.25"], "detector_beats_prior": wins}


def navigator(demo: Path) -> tuple[list[str], dict]:
    nav = demo / "nav"
    base = {a: _load(nav / f"r2r_{a}_metrics.json") for a in ("random", "forward")}
    bsg = _load(nav / "r2r_bsg_metrics.json")
    run = _load(demo / "nav_r2r" / "run.json")
    best = run.get("best", {}).get("step")
    trained = f"BSG navigator ({run['steps']} steps, {run['train_minutes']:.1f} min, best.pt of step {best})"
    lines = [f"Navigator, R2R val_unseen ({run.get('val_instructions', '?')} instructions)".ljust(58)
             + "    SR       SPL    TL (m)"]
    for name, m in (("random walk", base["random"]), ("forward (straight ahead, then stop)", base["forward"]),
                    (trained, bsg)):
        lines.append(f"  {name:<56}{_pct(m['sr'])}    {_pct(m['spl'])}    {m['tl']:6.2f}")
    margin = 100 * (bsg["sr"] - base["forward"]["sr"])
    wins = margin > 0
    ratio = bsg["sr"] / max(base["forward"]["sr"], 1e-9)
    lines.append(
        f"  verdict: the navigator {'beats' if wins else 'does NOT beat'} the forward baseline: {abs(margin):.2f} SR "
        f"points {'above' if wins else 'below'} it ({ratio:.2f}x its SR)"
    )
    return lines, {"sr": bsg["sr"], "spl": bsg["spl"], "forward_sr": base["forward"]["sr"],
                   "random_sr": base["random"]["sr"], "steps": run["steps"], "best_step": best,
                   "train_minutes": run["train_minutes"], "navigator_beats_forward": wins}


def pictures(demo: Path) -> list[str]:
    found = [
        ("the shards: one viewpoint's boxes on its images", sorted(demo.glob("show_*.png"))),
        ("the detector's boxes on the same viewpoint", sorted(demo.glob("det_*.png"))),
        ("precision-recall curves", sorted((demo / "eval_det").glob("pr_curves_*.png"))),
        ("learning curves", [p for p in (demo / "det" / "learning_curve.png", demo / "nav_r2r" / "learning_curve.png")
                             if p.exists()]),
        ("a random walk's episode", sorted((demo / "nav").glob("episode_*.png"))),
        ("the navigator's steps (map, BEV scores, choice)", sorted((demo / "nav" / "show_nav").glob("step_*.png"))),
    ]
    lines = ["Pictures:"]
    for what, paths in found:
        if paths:
            shown = os.path.commonpath([str(p) for p in paths]) if len(paths) > 1 else str(paths[0])
            more = f" ({len(paths)} files)" if len(paths) > 1 else ""
            lines.append(f"  {what:<50} {shown}{more}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demo", type=Path, help="the demo's output folder (DEMO of make demo)")
    demo = parser.parse_args().demo
    det_lines, det = detector(demo)
    nav_lines, nav = navigator(demo)
    print("\n".join(["", *det_lines, "", *nav_lines, "", *pictures(demo)]))
    tmp = demo / ".summary.json.tmp"
    tmp.write_text(json.dumps({"detector": det, "navigator": nav}, indent=1) + "\n")
    tmp.replace(demo / "summary.json")


if __name__ == "__main__":
    main()
