"""Benchmark of the BEV detector's forward pass: latency per viewpoint (six images), FLOP rate, peak memory.

The FLOPs of one forward are counted with ``torch.utils.flop_counter.FlopCounterMode`` (matmuls and
convolutions; ``grid_sample`` and element-wise work are not counted, so the rate is a lower bound) and the
achieved rate is reported as a ratio of the machine's dense fp32 matmul rate, measured in the same run.

    .venv/bin/python bench/bench_det.py [--device cpu|cuda] [--reps N] [--skip-paper]
"""

from __future__ import annotations

import argparse
import resource
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from bsg.det.config import load_config
from bsg.det.data import build_dataset, collate
from bsg.det.losses import build_criterion, weighted_total
from bsg.det.model import build_model
from bsg.det.predict import to_device
from bsg.det.toy import ToyReader, horizontal_rig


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


def peak_memory_mib(device) -> float:
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux; the process peak so far


def bench_forward(name, cfg, device, reps, gemm):
    model = build_model(cfg).to(device).eval()
    K, cam2ego, images = inputs(cfg.data.image_size, 1, device)
    counter = FlopCounterMode(display=False)  # its module tracker needs autograd on; only the forward is counted
    with counter:
        model(K, cam2ego, images=images)
    flops = counter.get_total_flops()
    with torch.no_grad():
        model(K, cam2ego, images=images)  # warm-up: first-touch allocations are not latency
        times = []
        for _ in range(reps):
            sync(device)
            t = time.perf_counter()
            model(K, cam2ego, images=images)
            sync(device)
            times.append(time.perf_counter() - t)
    best = min(times)
    params = sum(p.numel() for p in model.parameters()) / 1e6
    h, w = cfg.data.image_size
    print(
        f"{name:<34} {w}x{h:<6} {params:6.2f}M {1e3 * best:10.1f} ms {flops / 1e9:9.2f} GFLOP "
        f"{flops / best / 1e9:8.1f} GFLOP/s {flops / best / gemm:6.3f} {peak_memory_mib(device):9.0f} MiB"
    )


def bench_train_step(cfg, device, reps, batch):
    """One optimiser step as the engine does it (autocast when ``train.amp``, every loss term of the config)
    on toy viewpoints of the config's image size."""
    model = build_model(cfg).to(device).train()
    criterion, weights = build_criterion(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    reader = ToyReader({"train": batch}, image_size=cfg.data.image_size, max_boxes=8)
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
    print(
        f"train step, det_demo ({amp}), batch {batch}, {w}x{h}: {1e3 * best:.0f} ms/step, "
        f"{1e3 * best / batch:.0f} ms/viewpoint"
    )
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--skip-paper", action="store_true", help="skip the paper-sized model at 1280x1024")
    args = parser.parse_args()
    device = torch.device(args.device)
    gemm = matmul_rate(device)
    print(f"device {device}, {torch.get_num_threads()} threads; dense fp32 matmul (2048^3): {gemm / 1e9:.1f} GFLOP/s")
    print(
        f"{'forward, one viewpoint (6 images)':<34} {'input':<10} {'params':>7} {'latency':>13} {'FLOPs':>15} "
        f"{'rate':>16} {'/gemm':>6} {'peak mem':>13}"
    )
    runs = [
        ("det_demo (CNN, 3+3 layers, D 128)", load_config("det_demo")),
        ("det_demo at real size", load_config("det_demo", ["data.image_size=[1024, 1280]"])),
    ]
    if not args.skip_paper:
        runs.append(("det_paper (CNN, 6+6 layers, D 256)", load_config("det_paper")))
    for name, cfg in runs:
        bench_forward(name, cfg, device, args.reps, gemm)
    fp32 = bench_train_step(load_config("det_demo", ["train.amp=false"]), device, args.reps, batch=4)
    amp = bench_train_step(load_config("det_demo", ["train.amp=true"]), device, args.reps, batch=4)
    print(f"bf16 autocast / fp32 train-step time: {amp / fp32:.2f}")


if __name__ == "__main__":
    main()
