"""Detector checkpoints: the shared format of :mod:`bsg.runtime.checkpoint`, and the model rebuilt from one."""

from __future__ import annotations

import os

import torch

from bsg.det.config import DetConfig, from_saved
from bsg.runtime.checkpoint import load_checkpoint as _load_checkpoint


def load_checkpoint(path: str | os.PathLike, map_location="cpu") -> dict:
    """A detector checkpoint (InputError for a missing file, another format or a navigator checkpoint)."""
    return _load_checkpoint(path, map_location, kind="det")


def load_model(path: str | os.PathLike, device: torch.device | str = "cpu") -> tuple[torch.nn.Module, DetConfig]:
    """Rebuild the model from the config stored in a checkpoint (fields added since take the value the model was
    trained with, :func:`bsg.det.config.from_saved`) and load its weights (eval mode)."""
    from bsg.det.model import build_model

    ckpt = load_checkpoint(path)
    cfg = from_saved(ckpt["config"], f"{path}:config")
    model = build_model(cfg)
    model.load_state_dict(ckpt["model"])
    return model.to(device).eval(), cfg
