"""Numeric precision of the training forward: float32 on every CPU unless asked, bfloat16 autocast on a GPU.

``train.amp`` resolves here, once per run, to ``True`` (bfloat16 autocast) or ``False`` (float32):
- ``auto`` (the default of ``det_demo``): bfloat16 on a CUDA device with ``torch.cuda.is_bf16_supported()``,
  float32 on every CPU. The numbers of a CPU run then do not depend on the CPU kind: with bfloat16 wherever the CPU
  ran it natively, a detector table rerun on an AVX-512 BF16 machine (AMD EPYC family 26, 2026-12-24) trained
  another detector than the committed float32 runs under the same content key (val mAP@0.25 0.77 against 0.38 at
  step 500).
- ``fastest``: the former ``auto`` on a CPU, for speed over comparability: bfloat16 only when the CPU has native
  bfloat16 instructions (``avx512_bf16`` or ``amx_bf16`` in ``/proc/cpuinfo``, or oneDNN reporting bfloat16 support)
  *and* a short probe (a convolution and a matrix product, forward and backward, about a second) runs faster under
  autocast than in float32 (1.43x on that machine). Without native support bfloat16 is emulated and a training step
  is 30-40x slower (measured on an AVX2-only AMD EPYC), so it is never chosen there.
- ``true`` / ``false``: as set, whatever the device.
The choice and its reason are printed and stored in the run (``config.yaml`` holds the resolved value).
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")


def cpu_has_native_bf16() -> bool:
    """True when the CPU executes bfloat16 natively (cpuinfo flags, else oneDNN's own check)."""
    flags = _cpu_flags()
    if flags:
        return any(f in flags for f in NATIVE_BF16_FLAGS)
    check = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
    return bool(check()) if check is not None else False


def _cpu_flags() -> set[str]:
    """The first ``flags`` line of /proc/cpuinfo (empty where there is none, e.g. not Linux)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def probe_speedup(device: torch.device, rounds: int = 6) -> float:
    """float32 time / bfloat16-autocast time of a small convolution + matrix product, forward and backward.

    The two precisions alternate round by round and the fastest round of each counts, so a load on the machine
    slows both alike."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 32, 48, 64, generator=g).to(device)
    conv = torch.nn.Conv2d(32, 64, 3, padding=1).to(device)
    a = torch.randn(384, 384, generator=g).to(device).requires_grad_()
    best = {False: float("inf"), True: float("inf")}
    for r in range(2 * (rounds + 1)):  # the first round of each warms up
        bf16 = bool(r % 2)
        start = time.perf_counter()
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
            y = conv(x).float().mean() + (a @ a).float().mean()
        y.backward()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        if r >= 2:
            best[bf16] = min(best[bf16], time.perf_counter() - start)
    return best[False] / best[True]


def resolve_amp(setting, device: torch.device) -> tuple[bool, str]:
    """(use bfloat16 autocast, why) for ``train.amp`` = True, False, ``"auto"`` or ``"fastest"`` on ``device``."""
    if setting is True or setting is False:
        return setting, "set in the config"
    if device.type == "cuda":
        ok = torch.cuda.is_bf16_supported()
        return ok, f"{setting}: the GPU " + ("supports bfloat16" if ok else "lacks bfloat16")
    if setting == "auto":
        return False, "auto: float32 on a CPU (the same numbers on every CPU kind; train.amp=fastest may use bfloat16)"
    if not cpu_has_native_bf16():
        return False, "fastest: the CPU has no native bfloat16 (float32)"
    speedup = probe_speedup(device)
    if speedup > 1.05:
        return True, f"fastest: native bfloat16, probe {speedup:.2f}x faster than float32"
    return False, f"fastest: native bfloat16 but the probe is not faster ({speedup:.2f}x): float32"


def run_amp(setting, device: torch.device, resume_from=None, kind: str | None = None) -> tuple[bool, str]:
    """:func:`resolve_amp` for a training run; a run resumed from the checkpoint ``resume_from`` with ``auto`` or
    ``fastest`` keeps the precision it started with (the resolved value its config holds), whatever this machine is."""
    if resume_from is not None and setting in ("auto", "fastest"):
        from bsg.runtime.checkpoint import load_checkpoint

        setting = load_checkpoint(resume_from, kind=kind)["config"]["train"]["amp"]
    return resolve_amp(setting, device)
