"""What ``bsg navigate --record`` costs: time per episode with and without recording, file size, peak memory.

Synthesises a small world (``m3d2 synth``: 3 houses, images ``--image-size``) in a temporary folder (or reads
``--world``), writes made-up feature stores (BEV 11 x 11 x 8, 18 panoramic views x 8, the BBoxes.json objects),
trains the tiny navigator of the tests for two steps on REVERIE (its greedy episodes walk several steps and
ground an object), then runs ``navigate`` on val_unseen without and with ``--record`` (best of ``--repeats``, in
this process) and prints per episode: milliseconds, the recording's overhead (absolute and as a ratio), decisions,
MCAP bytes (zstd chunks; the JPEG share of the messages' bytes), and the peak of Python / numpy allocations of
each (tracemalloc, in one more untimed run: it slows Python code).

Run: ``.venv/bin/python bench/bench_nav_record.py [--image-size 64x48] [--repeats 3] [--world DIR]``.
"""

from __future__ import annotations

import argparse
import tempfile
import zlib
from pathlib import Path

import numpy as np
from bench_ply import timed  # best of n untraced runs, peak memory of one more
from mcap.reader import make_reader

from bsg.cli import main as bsg
from bsg.features import ViewpointObjects, write_bev_store, write_object_store, write_pano_store
from bsg.nav.world import NavWorld
from bsg.navigator.navigate import navigate
from bsg.navigator.stores import open_stores
from m3d2.synth.world import SynthConfig, synth_world

NAV = ["model.hidden=32", "model.num_heads=4", "model.ffn_dim=64", "model.text_layers=1", "model.pano_layers=1",
       "model.bsg_layers=1", "model.dropout=0.0", "train.device=cpu", "train.max_steps=2", "train.batch_size=2",
       "train.eval_every=2", "train.ckpt_every=1", "train.log_every=1", "data.val_episodes=2"]


def write_stores(world: NavWorld, root: Path, dim: int = 8) -> list[str]:
    """Deterministic random stores of every viewpoint; the ``--bev --pano --objects`` arguments."""
    keys = sorted((scan, vp) for scan in world.scans() for vp in world.graph(scan).ids)
    c = (np.arange(11) + 0.5) / 11 * 10 - 5
    yy, xx = np.meshgrid(c, c, indexing="ij")
    cells = np.stack([xx, yy], -1).reshape(-1, 2).astype(np.float32)
    rngs = [np.random.default_rng(zlib.crc32(f"{s}/{v}".encode())) for s, v in keys]
    bev = np.stack([r.normal(size=(121, dim)) for r in rngs]).astype(np.float32)
    write_bev_store(root / "bev", keys, [bev], cells, "float32", {"grid": {"bev_h": 11, "bev_w": 11}})
    angles = np.stack([np.tile(np.arange(6) * np.pi / 3, 3), np.repeat([-np.pi / 6, 0.0, np.pi / 6], 6)], -1)
    pano = np.stack([r.normal(size=(18, dim)) for r in rngs]).astype(np.float32)
    write_pano_store(root / "pano", keys, [pano], np.repeat(angles[None], len(keys), 0).astype(np.float32),
                     "float32", {})
    boxes = world.bboxes()
    items = []
    for (scan, vp), r in zip(keys, rngs):
        ids = np.asarray(sorted(boxes.get((scan, vp), {})) + [10_000], dtype=np.int64)
        items.append(ViewpointObjects(r.normal(size=(len(ids), dim)).astype(np.float32), ids,
                                      r.uniform(-1, 1, (len(ids), 2)).astype(np.float32),
                                      r.integers(0, 17, len(ids)).astype(np.int64)))
    write_object_store(root / "objects", keys, items, "float32", {})
    return ["--bev", str(root / "bev"), "--pano", str(root / "pano"), "--objects", str(root / "objects")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", help="an existing world folder (default: synthesise one)")
    ap.add_argument("--image-size", default="64x48", help="WxH of the synthesised images (default 64x48)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data = Path(args.world) if args.world else tmp / "world"
        if not args.world:
            w, h = (int(x) for x in args.image_size.split("x"))
            synth_world(data, SynthConfig(houses=3, seed=0, width=w, height=h, r2r_paths_per_house=6,
                                          reverie_paths_per_house=3), workers=1, progress=False)
        world = NavWorld(data)
        stores = write_stores(world, tmp)
        run = ["train-nav", "--dataset", "reverie", "--data", str(data), *stores, "--out", str(tmp / "run"),
               "--config", "nav_demo", "--no-progress"]
        assert bsg(run + [x for s in NAV for x in ("--set", s)]) == 0
        opened = open_stores(stores[1], stores[3], stores[5])
        ckpt = str(tmp / "run" / "best.pt")

        def go(record=None):
            return navigate(ckpt, data, "reverie", "val_unseen", opened, record=record)

        go()  # warm-up: torch's one-time set-up, the stores' page cache
        plain_s, plain_peak, plain = timed(go, args.repeats)
        rec_s, rec_peak, recorded = timed(lambda: go(tmp / "rec"), args.repeats)
        assert plain == recorded
        files = sorted((tmp / "rec").glob("*.mcap"))
        sizes = np.array([f.stat().st_size for f in files])
        jpeg, payload, decisions = 0, 0, 0
        for f in files:
            with open(f, "rb") as fh:
                for _, channel, message in make_reader(fh).iter_messages():
                    jpeg += len(message.data) if channel.topic.startswith("/camera/") else 0
                    payload += len(message.data)
                    decisions += channel.topic == "/bev"
        n = len(plain)
    print(f"world {data if args.world else 'synth ' + args.image_size}  reverie val_unseen: {n} episodes, "
          f"{decisions / n:.1f} decisions per episode, best of {args.repeats}")
    print(f"navigate            {1000 * plain_s / n:8.1f} ms / episode   peak traced {plain_peak / 2**20:6.1f} MiB")
    print(f"navigate --record   {1000 * rec_s / n:8.1f} ms / episode   peak traced {rec_peak / 2**20:6.1f} MiB")
    print(f"recording overhead  {1000 * (rec_s - plain_s) / n:8.1f} ms / episode   ratio {rec_s / plain_s:.2f}x")
    print(f"file size           {sizes.mean() / 1024:8.1f} KiB / episode (min {sizes.min() / 1024:.1f}, max "
          f"{sizes.max() / 1024:.1f}), {sizes.mean() / (decisions / n) / 1024:.1f} KiB / decision, "
          f"JPEGs {100 * jpeg / payload:.0f} % of the messages' bytes")


if __name__ == "__main__":
    main()
