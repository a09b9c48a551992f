"""``bsg show-nav``: a PNG per step of one episode, showing how the navigator decided.

bsg show-nav --ckpt RUN/best.pt --data WORLD --dataset r2r --split val_unseen --instr-id ID --bev B --pano P -o DIR

Each picture (world frame, metres, north = +y): the map's visited / observed nodes, the current node and its
candidates, the reference path; the 11 x 11 grid-level scores s^l as a heat map over the BEV cells around the agent;
beside each candidate its Gaussian-pooled score (BSG branch) and the panoramic branch's score; the fused choice
(probabilities in percent); the instruction as the title.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np
import torch

from bsg.nav.data import add_task_arguments, load_episodes
from bsg.nav.world import NavWorld
from bsg.navigator.engine import build_agent, check_stores, load_navigator
from bsg.navigator.stores import add_store_arguments, match_checkpoint, open_stores
from m3d2.errors import InputError
from m3d2.io.atomic import write_bytes_atomic


def trace_episode(ckpt: str, data, dataset: str, split: str, instr_id: str, stores, device="cpu"):
    """(episode, world, recorded steps, submission entry) of one greedy episode."""
    model, cfg, tokenizer, meta = load_navigator(ckpt, device)
    if cfg.train.threads:
        torch.set_num_threads(cfg.train.threads)
    check_stores(cfg, dataset, stores)
    match_checkpoint(stores, meta, f"--ckpt {ckpt}", ckpt)
    world = NavWorld(data)
    episodes = [ep for ep in load_episodes(world, dataset, split) if ep.instr_id == instr_id]
    if not episodes:
        raise InputError(f"instruction {instr_id} is not in {dataset} {split}")
    agent = build_agent(model, cfg, world, dataset, tokenizer, stores, device)
    agent.trace = {}
    with torch.no_grad():
        entry = agent.rollout(episodes[:1], "argmax")["entries"][0]
    return episodes[0], world, agent.trace[0], entry, np.asarray(stores.bev.cell_centres) if stores.bev else None


def draw_step(ep, world, step: dict, t: int, cells, entry) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    graph = world.graph(ep.scan)
    fig, ax = plt.subplots(figsize=(8, 8))
    pos = graph.positions
    for i in range(len(graph)):
        for j in graph.neighbours(i):
            if i < j:
                ax.plot(pos[[i, j], 0], pos[[i, j], 1], color="0.88", lw=0.8, zorder=0)
    here = step["position"]
    if "grid" in step and cells is not None:
        xs, ys = np.unique(cells[:, 0]), np.unique(cells[:, 1])
        half = np.array([np.diff(xs).mean(), np.diff(ys).mean()]) / 2
        grid = step["grid"].reshape(len(ys), len(xs))  # cell i = h * bev_w + w: rows along y
        extent = [here[0] + xs[0] - half[0], here[0] + xs[-1] + half[0], here[1] + ys[0] - half[1],
                  here[1] + ys[-1] + half[1]]
        im = ax.imshow(grid, origin="lower", extent=extent, cmap="viridis", alpha=0.5, zorder=1)
        fig.colorbar(im, ax=ax, shrink=0.6, label="grid-level score s^l (logit)")
    ref = pos[graph.indices(ep.path)] if ep.has_goal else pos[[graph.index[ep.start]]]
    ax.plot(ref[:, 0], ref[:, 1], "-", color="tab:green", lw=3, alpha=0.6, label="reference path", zorder=2)
    walked = pos[[graph.index[vp] for vp, _, _ in entry["trajectory"]]]
    ax.plot(walked[:, 0], walked[:, 1], "--", color="tab:red", lw=1.5, label="agent (whole episode)", zorder=3)
    mp, visited = step["map_positions"], np.array(step["visited"])
    ax.scatter(mp[visited, 0], mp[visited, 1], c="k", s=40, label="visited", zorder=4)
    ax.scatter(mp[~visited, 0], mp[~visited, 1], facecolors="none", edgecolors="k", s=40, label="observed",
               zorder=4)
    ax.scatter([here[0]], [here[1]], marker="*", c="tab:red", s=250, label="current", zorder=5)
    probs = step["probs"]
    choice = int(np.argmax(probs))
    for k, node in enumerate(step["cand_nodes"]):
        p = mp[node]
        if visited[node]:
            ax.annotate("visited", p[:2], xytext=(6, 6), textcoords="offset points", fontsize=7, zorder=6)
            continue
        text = [f"p {100 * probs[node + 1]:.0f} %"]
        if "pool_w" in step and "grid" in step:
            text.append(f"s^c {float((step['grid'][step['pool_idx'][k]] * step['pool_w'][k]).sum()):.2f}")
        if "pano" in step:
            text.append(f"pano {step['pano'][node + 1]:.2f}")
        ax.annotate("\n".join(text), p[:2], xytext=(6, 6), textcoords="offset points", fontsize=7,
                    bbox={"boxstyle": "round", "fc": "w", "alpha": 0.8}, zorder=6)
    if choice == 0:
        verdict = f"choice: stop ({100 * probs[0]:.0f} %)"
    else:
        target = mp[choice - 1]
        ax.annotate("", target[:2], here[:2], arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 2}, zorder=6)
        node = step["map_ids"][choice - 1][:8]
        verdict = f"choice: node {node} ({100 * probs[choice]:.0f} %), stop {100 * probs[0]:.0f} %"
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="lower left", fontsize=7)
    words = ep.instruction.split()
    lines = [" ".join(words[i : i + 14]) for i in range(0, len(words), 14)]
    ax.set_title(f"{ep.instr_id}  step {t + 1}: {verdict}\n" + "\n".join(lines), fontsize=8, loc="left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ckpt", required=True, help="checkpoint written by 'bsg train-nav'")
    add_task_arguments(parser)
    add_store_arguments(parser)
    parser.add_argument("--instr-id", required=True, help="the instruction to show (e.g. from a submission)")
    parser.add_argument("--steps", help="comma-separated step numbers (1-based; default: every step)")
    parser.add_argument("-o", "--out", required=True, help="output folder for step_<k>.png")


def run(args: argparse.Namespace) -> int:
    stores = open_stores(args.bev, args.pano, args.objects)
    ep, world, trace, entry, cells = trace_episode(args.ckpt, args.data, args.dataset, args.split, args.instr_id,
                                                   stores)
    wanted = range(len(trace)) if not args.steps else [int(x) - 1 for x in args.steps.split(",")]
    out = Path(args.out)
    for t in wanted:
        if not 0 <= t < len(trace):
            raise InputError(f"--steps: step {t + 1} is not one of the episode's 1..{len(trace)}")
        write_bytes_atomic(out / f"step_{t + 1:02d}.png", draw_step(ep, world, trace[t], t, cells, entry))
    print(f"{ep.instr_id}: {len(trace)} steps, {len(list(wanted))} pictures -> {out}")
    return 0
