"""Benchmark of the BEV detector's forward pass per view transformer: latency per viewpoint (six images), FLOPs,
FLOP rate and peak memory, for BEVFormer's voxel sampling, LSS's depth lift-splat and BEVDepth's (LSS with a
camera-aware depth net) at 160x128 and 1280x1024.

The FLOPs of one forward are counted with ``torch.utils.flop_counter.FlopCounterMode`` (matmuls and
convolutions), in total and for the view transformer alone (``encoder``); element-wise work is not counted:
BEVFormer's ``grid_sample``, LSS's outer product and scatter-add (and BEVDepth's channel gates), whose size
``est`` gives (:func:`uncounted_encoder_flops`). The achieved rate is reported as a ratio of the machine's dense
fp32 matmul rate, measured in the same run. Each forward runs in a fresh process, and its peak memory is counted
from just before the model is built (weights, inputs and the no-grad forward's activations): on CPU the peak
resident set over the resident set then (Linux ``/proc/self/clear_refs``), on CUDA the peak allocated over the
allocated.
Depth supervision (BEVDepth's, and the BEVFormer-style model's ``model.dense_depth_aux`` head) is training-only:
the forward rows are inference; the train-step rows include its loss, on toy depth images (:class:`ToyDepthReader`).

With ``--decoders global deformable deformable+image`` every forward row is repeated per decoder (the head's
cross-attention to the BEV: ``model.decoder_attention``, and ``model.decoder_image_attention``), with its ratios
to the global one; the default is today's, the deformable decoder alone.

    .venv/bin/python bench/bench_det.py [--device auto|cpu|cuda|cuda:N] [--reps N] [--views bevformer lss bevdepth]
        [--decoders global deformable deformable+image] [--skip-paper] [--skip-train]
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import resource
import time

import cv2
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from bsg.det.config import load_config
from bsg.det.data import build_dataset, collate
from bsg.det.losses import build_criterion, weighted_total
from bsg.det.model import build_model
from bsg.det.predict import to_device
from bsg.det.toy import ToyReader, horizontal_rig
from bsg.runtime.distributed import add_device_argument, resolve_device
from m3d2.errors import InputError


class ToyDepthReader(ToyReader):
    """:class:`bsg.det.toy.ToyReader` with depth images (16-bit PNGs, 0.25 mm units, as a ``--with-depth`` build),
    random z-depths in [0.5, 11) m with 20 % holes: enough to time the depth loss, not to learn from."""

    has_depth = True

    def sample(self, scan, viewpoint, images=True, depth=False):
        s = super().sample(scan, viewpoint, images)
        if not depth:
            return s
        rng = np.random.default_rng(int(viewpoint[2:]))
        metres = rng.uniform(0.5, 11.0, (6, self.height, self.width)) * (rng.random((6, self.height, self.width)) > 0.2)
        pngs = tuple(cv2.imencode(".png", np.round(d * 4000).astype(np.uint16))[1].tobytes() for d in metres)
        return dataclasses.replace(s, depth_png=pngs)


def sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def matmul_rate(device, n: int = 2048, reps: int = 10) -> float:
    """Dense fp32 GEMM rate in FLOP/s (n x n times n x n, best of ``reps``)."""
    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(reps):
        sync(device)
        t = time.perf_counter()
        torch.mm(a, b)
        sync(device)
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best


def inputs(image_hw, batch, device):
    K, cam2ego = horizontal_rig(image_hw[1], image_hw[0])
    K = torch.from_numpy(K).float()[None].expand(batch, -1, -1, -1).to(device)
    cam2ego = torch.from_numpy(cam2ego).float()[None].expand(batch, -1, -1, -1).to(device)
    images = torch.randint(0, 256, (batch, 6, 3, *image_hw), dtype=torch.uint8, device=device)
    return K, cam2ego, images


def reset_peak_memory(device) -> float:
    """Start a peak-memory window; returns the memory in use now, MiB (CUDA: allocated; CPU: resident set, with
    Linux's peak RSS reset through ``/proc/self/clear_refs``, else the process peak so far)."""
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
        return torch.cuda.memory_allocated(device) / 2**20
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # resets VmHWM to the current RSS
        return _proc_status_mib("VmRSS")
    except OSError:
        return peak_memory_mib(device)


def _proc_status_mib(field: str) -> float:
    with open("/proc/self/status") as f:
        line = next(x for x in f if x.startswith(field + ":"))
    return int(line.split()[1]) / 1024  # kB


def peak_memory_mib(device) -> float:
    """CUDA: the peak allocated since the last reset; CPU: the peak resident set (VmHWM) since the last reset."""
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    try:
        return _proc_status_mib("VmHWM")
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux; the process peak so far


def uncounted_encoder_flops(cfg, feat_hw) -> float:
    """FLOPs of the view transformer's element-wise work that ``FlopCounterMode`` does not see, per viewpoint:
    BEVFormer's bilinear ``grid_sample`` (4 taps, a multiply and an add per channel) and the weighting of its
    samples; LSS's outer product and scatter-add (a multiply and an add per frustum point and channel), plus
    BEVDepth's two channel gates (a multiply per feature and gate)."""
    m, (Hf, Wf), N = cfg.model, feat_hw, 6
    if m.view_transformer in ("lss", "bevdepth"):
        bins = round((m.depth_range[1] - m.depth_range[0]) / m.depth_step)
        gates = 2.0 * N * Hf * Wf * m.embed_dim if m.view_transformer == "bevdepth" else 0.0
        return 2.0 * N * bins * Hf * Wf * m.embed_dim + gates
    samples = N * m.bev_h * m.bev_w * m.num_z * m.num_offsets
    return m.encoder_layers * samples * m.embed_dim * (8 + 2)


def forward_stats(cfg, device_name: str, reps: int) -> dict:
    """Latency (best of ``reps``), FLOPs and peak memory of one no-grad forward; run in a fresh process."""
    torch.manual_seed(0)
    device = torch.device(device_name)
    base = reset_peak_memory(device)
    model = build_model(cfg).to(device).eval()
    K, cam2ego, images = inputs(cfg.data.image_size, 1, device)
    with torch.no_grad():
        model(K, cam2ego, images=images)  # warm-up: first-touch allocations are not latency
        times = []
        for _ in range(reps):
            sync(device)
            t = time.perf_counter()
            model(K, cam2ego, images=images)
            sync(device)
            times.append(time.perf_counter() - t)
        feat_hw = tuple(model.camera_features(images, None, None)[0].shape[-2:])
    peak = peak_memory_mib(device) - base  # read before the FLOP count, which runs with autograd on
    counter = FlopCounterMode(display=False)  # its module tracker needs autograd on; only the forward is counted
    with counter:
        model(K, cam2ego, images=images)
    by_module = counter.get_flop_counts()
    return {
        "latency": min(times),
        "flops": counter.get_total_flops(),
        "encoder_flops": sum(by_module.get("BEVDetector.encoder", {}).values()),
        "uncounted": uncounted_encoder_flops(cfg, feat_hw),
        "params": sum(p.numel() for p in model.parameters()) / 1e6,
        "peak_mib": peak,
    }


def bench_forward(name, cfg, device, reps, gemm) -> dict:
    """One row of the table; the forward runs in a spawned process of its own (its own peak memory)."""
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        r = pool.apply(forward_stats, (cfg, str(device), reps))
    h, w = cfg.data.image_size
    best, flops = r["latency"], r["flops"]
    print(
        f"{name:<24} {cfg.model.view_transformer:<9} {w}x{h:<6} {r['params']:6.2f}M {1e3 * best:9.1f} ms "
        f"{flops / 1e9:8.2f} {r['encoder_flops'] / 1e9:8.3f} {r['uncounted'] / 1e9:7.3f} GFLOP "
        f"{flops / best / 1e9:7.1f} GFLOP/s {flops / best / gemm:6.3f} {r['peak_mib']:9.0f} MiB"
    )
    return r


def bench_train_step(cfg, device, reps, batch):
    """One optimiser step as the engine does it (autocast when ``train.amp``, every loss term of the config)
    on toy viewpoints of the config's image size."""
    model = build_model(cfg).to(device).train()
    criterion, weights = build_criterion(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    reader = ToyDepthReader({"train": batch}, image_size=cfg.data.image_size, max_boxes=8)
    dataset = build_dataset(cfg, reader, reader.keys("train"), train=True)
    b = to_device(collate([dataset[i] for i in range(batch)]), device)
    times = []
    for _ in range(reps + 1):
        sync(device)
        t = time.perf_counter()
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=cfg.train.amp):
            out = model(b["K"], b["cam2ego"], images=b["images"])
        loss = weighted_total(criterion({k: v.float() for k, v in out.items()}, b["targets"]), weights)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sync(device)
        times.append(time.perf_counter() - t)
    best = min(times[1:])
    h, w = cfg.data.image_size
    amp = "bf16 autocast" if cfg.train.amp else "fp32"
    view = cfg.model.view_transformer + (" + dense_depth_aux" if cfg.model.dense_depth_aux else "")
    print(
        f"train step, det_demo {view} ({amp}), batch {batch}, {w}x{h}: {1e3 * best:.0f} ms/step, "
        f"{1e3 * best / batch:.0f} ms/viewpoint"
    )
    return best


VIEWS = ("bevformer", "lss", "bevdepth")
DECODERS = {
    "global": ["model.decoder_attention=global"],
    "deformable": ["model.decoder_attention=deformable"],
    "deformable+image": ["model.decoder_attention=deformable", "model.decoder_image_attention=true"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_device_argument(parser)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--views", nargs="+", choices=VIEWS, default=list(VIEWS), help="view transformers to run")
    parser.add_argument("--decoders", nargs="+", choices=list(DECODERS), default=["deformable"],
                        help="decoders to run each forward with (default: deformable, today's)")  # fmt: skip
    parser.add_argument("--skip-paper", action="store_true", help="skip the paper-sized model at 1280x1024")
    parser.add_argument("--skip-train", action="store_true", help="skip the train-step timings")
    args = parser.parse_args()
    try:
        device = resolve_device(args.device)
    except InputError as e:
        parser.error(str(e))
    gemm = matmul_rate(device)
    print(f"device {device}, {torch.get_num_threads()} threads; dense fp32 matmul (2048^3): {gemm / 1e9:.1f} GFLOP/s")
    print(
        f"{'forward, one viewpoint':<24} {'view':<9} {'input':<10} {'params':>7} {'latency':>12} {'total':>9} "
        f"{'encoder':>8} {'+est':>7} {'FLOPs':>5} {'rate':>15} {'/gemm':>6} {'peak mem':>13}"
    )
    runs = [
        ("det_demo (D 128)", "det_demo", []),
        ("det_demo at real size", "det_demo", ["data.image_size=[1024, 1280]"]),
    ]
    if not args.skip_paper:
        runs.append(("det_paper (6+6, D 256)", "det_paper", []))
    results = {}
    for name, config, over in runs:
        for view in args.views:
            for decoder in args.decoders:
                cfg = load_config(config, [*over, f"model.view_transformer={view}", *DECODERS[decoder]])
                label = name if args.decoders == ["deformable"] else f"{name}, {decoder}"
                results[name, view, decoder] = bench_forward(label, cfg, device, args.reps, gemm)
    if "global" in args.decoders:
        for (name, view, decoder), b in results.items():
            if decoder != "global":
                a = results[name, view, "global"]
                print(
                    f"{decoder} / global decoder, {name}, {view}: latency {b['latency'] / a['latency']:.2f}, total "
                    f"FLOPs {b['flops'] / a['flops']:.3f}, params {b['params'] / a['params']:.3f}, "
                    f"peak memory {b['peak_mib'] / max(a['peak_mib'], 1e-9):.2f}"
                )
    others = [v for v in args.views if v != "bevformer"] if "bevformer" in args.views else []
    decoder = args.decoders[0]
    for view in others:
        for name, _, _ in runs:
            a, b = results[name, "bevformer", decoder], results[name, view, decoder]
            enc = (b["encoder_flops"] + b["uncounted"]) / (a["encoder_flops"] + a["uncounted"])
            print(
                f"{view} / bevformer, {name}: latency {b['latency'] / a['latency']:.2f}, total FLOPs "
                f"{b['flops'] / a['flops']:.2f}, view-transformer FLOPs (with est) {enc:.2f}, "
                f"peak memory {b['peak_mib'] / max(a['peak_mib'], 1e-9):.2f}"
            )
    if args.skip_train:
        return
    variants = [[f"model.view_transformer={view}"] for view in args.views]
    if "bevformer" in args.views:  # the training-only depth head's cost (its forward at inference is bevformer's)
        variants.append(["model.view_transformer=bevformer", "model.dense_depth_aux=true"])
    for over in variants:
        fp32 = bench_train_step(load_config("det_demo", ["train.amp=false", *over]), device, args.reps, batch=4)
        amp = bench_train_step(load_config("det_demo", ["train.amp=true", *over]), device, args.reps, batch=4)
        print(f"{' '.join(over)}: bf16 autocast / fp32 train-step time: {amp / fp32:.2f}")


if __name__ == "__main__":
    main()
