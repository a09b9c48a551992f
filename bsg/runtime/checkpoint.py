"""Checkpoints: config dict, model, optimiser, scheduler, RNG states and step, loadable with ``weights_only``.

The RNG states are stored as tensors and plain Python values (no pickled numpy objects), so
``torch.load(path, weights_only=True)`` reads every checkpoint this module writes.
"""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import torch

from m3d2.errors import InputError
from m3d2.io.atomic import atomic_write

FORMAT_VERSION = 1


def rng_state() -> dict:
    """The global RNG states (torch, CUDA, Python, numpy's legacy one that third-party code may draw from)."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002 (the legacy global is what we save)
    state = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": random.getstate(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"]))  # noqa: NPY002
    random.setstate(_tuples(state["python"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _tuples(x):
    return tuple(_tuples(v) for v in x) if isinstance(x, (list, tuple)) else x


def save_checkpoint(path: str | os.PathLike, **content) -> None:
    """Write ``content`` (plus the format version) atomically with ``torch.save``."""
    with atomic_write(path, "wb") as f:
        torch.save({"format_version": FORMAT_VERSION, **content}, f)


def load_checkpoint(path: str | os.PathLike, map_location="cpu", kind: str | None = None) -> dict:
    """Read a checkpoint written by :func:`save_checkpoint`; ``kind`` (``det``, ``nav``), when given, must match
    the checkpoint's ``kind`` entry (a checkpoint without one is a detector's, the first kind there was)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises UnpicklingError, RuntimeError, EOFError ... for what it cannot read
        raise InputError(f"{path}: not a bsg checkpoint ({type(e).__name__}: {str(e).splitlines()[0][:80]})") from e
    if not isinstance(ckpt, dict) or ckpt.get("format_version") != FORMAT_VERSION or "config" not in ckpt:
        raise InputError(f"{path}: not a bsg checkpoint (format_version {FORMAT_VERSION})")
    if kind is not None and ckpt.get("kind", "det") != kind:
        names = {"det": "a detector ('bsg train-det')", "nav": "a navigator ('bsg train-nav')"}
        raise InputError(f"{path}: a {ckpt.get('kind', 'det')} checkpoint, expected {names.get(kind, kind)} checkpoint")
    return ckpt
