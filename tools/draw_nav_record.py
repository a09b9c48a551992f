#!/usr/bin/env python3
"""Draw one step of a ``bsg navigate --record`` episode (an .mcap) as a PNG: what Foxglove shows, without Foxglove.

    tools/draw_nav_record.py EPISODE.mcap [--step K] -o step.png

Left, top-down in the world frame (metres): the reference path, the BSG grid scores around the agent (``/bev``),
the map's edges, visited and observed nodes (with their fused probability), the current node, the heading and the
chosen node (``/map``, ``/agent``); right: each branch's probabilities of stop and the candidates (``/decision``)
and the six horizontal camera images (``/camera/<k>``); the instruction as the title. Only the recording is read.
"""

from __future__ import annotations

try:
    import bsg  # noqa: F401
except ModuleNotFoundError:  # run from a shell without the venv: re-run with the repository's .venv
    from _venv import rerun_with_repo_venv

    rerun_with_repo_venv("bsg")

import argparse  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402
from PIL import Image  # noqa: E402

SECOND_NS = 1_000_000_000


def read_recording(path) -> dict[str, dict[int, object]]:
    """topic -> {log time in seconds: decoded message} (JSON as dicts, protobuf as messages)."""
    decoders, out = DecoderFactory(), defaultdict(dict)
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding == "json":
                value = json.loads(message.data)
            else:
                value = decoders.decoder_for(channel.message_encoding, schema)(message.data)
            out[channel.topic][message.log_time // SECOND_NS] = value
    return out


def _xy(points) -> np.ndarray:
    return np.array([[p.x, p.y] for p in points]).reshape(-1, 2)


def draw_step(rec: dict[str, dict[int, object]], step: int) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 6.8))
    grid = fig.add_gridspec(3, 6, width_ratios=[1] * 6, height_ratios=[1, 1, 0.8])
    ax = fig.add_subplot(grid[:2, :3])
    bars = fig.add_subplot(grid[:2, 3:])
    tf = rec["/agent"][step]
    here = np.array([tf.translation.x, tf.translation.y])
    if step in rec.get("/bev", {}):
        g = rec["/bev"][step]
        rows = len(g.data) // g.row_stride
        scores = np.frombuffer(g.data, dtype="<f4").reshape(rows, g.column_count)
        x0, y0 = g.pose.position.x, g.pose.position.y
        extent = [x0, x0 + g.column_count * g.cell_size.x, y0, y0 + rows * g.cell_size.y]
        im = ax.imshow(scores, origin="lower", extent=extent, cmap="viridis", alpha=0.55, zorder=0)
        fig.colorbar(im, ax=ax, shrink=0.6, label="/bev grid score s^l (logit)")
    reference = rec.get("/reference_path", {}).get(0)
    if reference is not None:
        ref = _xy(reference.entities[0].lines[0].points)
        ax.plot(ref[:, 0], ref[:, 1], "-", color="tab:green", lw=4, alpha=0.6, label="reference path", zorder=1)
    ents = {e.id: e for e in rec["/map"][step].entities}
    edges = _xy(ents["edges"].lines[0].points)
    for a, b in zip(edges[0::2], edges[1::2]):
        ax.plot([a[0], b[0]], [a[1], b[1]], color="0.55", lw=1, zorder=2)
    for name, style in (("visited", {"c": "0.2", "s": 45}), ("observed", {"c": "tab:orange", "s": 35})):
        xy = np.array([[s.pose.position.x, s.pose.position.y] for s in ents[name].spheres]).reshape(-1, 2)
        ax.scatter(xy[:, 0], xy[:, 1], label=name, zorder=3, **style)
    for t in ents["observed"].texts:
        ax.annotate(t.text, (t.pose.position.x, t.pose.position.y), xytext=(5, 5), textcoords="offset points",
                    fontsize=7, color="tab:orange", zorder=5)
    ax.scatter([here[0]], [here[1]], marker="*", c="tab:red", s=260, label="current", zorder=4)
    yaw = 2 * np.arctan2(tf.rotation.z, tf.rotation.w)  # the agent frame's x axis: its heading
    ax.annotate("", here + 0.8 * np.array([np.cos(yaw), np.sin(yaw)]), here,
                arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.5}, zorder=4)
    if "chosen" in ents:
        a, b = _xy(ents["chosen"].lines[0].points)
        ax.annotate("", b, a, arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 2.5}, zorder=4)
    shown = [edges, here[None], *(np.array([[x.pose.position.x, x.pose.position.y] for x in e.spheres]).reshape(-1, 2)
                                   for e in ents.values())]
    if step in rec.get("/bev", {}):
        shown.append(np.array(extent).reshape(2, 2).T)
    if reference is not None:
        shown.append(ref)
    lo, hi = np.concatenate(shown).min(0) - 0.5, np.concatenate(shown).max(0) + 0.5  # the map and the grid
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, world)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=7)
    d = rec["/decision"][step]
    labels = ["stop"] + [vp[:6] + (" (adj)" if adj else "") for vp, adj in zip(d["candidates"], d["adjacent"])]
    branches = [b for b in ("fused", "pano", "bsg") if b in d]
    width = 0.8 / len(branches)
    for i, b in enumerate(branches):
        values = [d["stop"][b], *d[b]]
        bars.barh(np.arange(len(labels)) + i * width, values, height=width, label=b)
    bars.set_yticks(np.arange(len(labels)) + 0.4 - width / 2, labels, fontsize=7)
    bars.invert_yaxis()
    bars.set_xlabel("probability (/decision)")
    chosen = d["chosen"][:6] if d["chosen"] else "stop"
    bars.set_title(f"choice: {chosen} ({100 * d['chosen_prob']:.0f} %)", fontsize=9)
    bars.legend(fontsize=7, loc="lower right")
    for k in range(6):
        cam = fig.add_subplot(grid[2, k])
        image = rec.get(f"/camera/{k}", {}).get(step)
        if image is not None:
            cam.imshow(np.asarray(Image.open(io.BytesIO(image.data)).convert("RGB")))
        cam.set_title(f"/camera/{k}", fontsize=7)
        cam.axis("off")
    log = rec["/instruction"][0]
    words = log.message.split()
    lines = [" ".join(words[i : i + 18]) for i in range(0, len(words), 18)]
    fig.suptitle(f"{log.name}  step {step}:  " + "\n".join(lines), fontsize=8, x=0.01, ha="left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=72)
    plt.close(fig)
    return buf.getvalue()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mcap", type=Path, help="an episode written by 'bsg navigate --record'")
    parser.add_argument("--step", type=int, default=0, help="the decision to draw (0-based, = its log time in s)")
    parser.add_argument("-o", "--out", type=Path, required=True, help="output PNG")
    args = parser.parse_args()
    rec = read_recording(args.mcap)
    steps = sorted(rec["/decision"])[:-1]  # the last message is the episode's end, not a decision
    if args.step not in steps:
        parser.error(f"--step {args.step}: the episode's decisions are 0..{len(steps) - 1}")
    args.out.write_bytes(draw_step(rec, args.step))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
