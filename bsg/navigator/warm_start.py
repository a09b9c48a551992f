"""``bsg train-nav --init CKPT``: start finetuning from the weights of a ``bsg pretrain`` or ``bsg train-nav`` run.

The run takes the checkpoint's vocabulary (the text embeddings are rows of that vocabulary, so a vocabulary
rebuilt from other instructions would misread them) and loads every navigator tensor the two networks share,
strictly: a shared name with another shape is an error that names the config fields and store sizes that differ.
A pretraining checkpoint's heads (MLM, MRC, progress monitor; everything outside its navigator) are dropped;
navigator tensors the checkpoint lacks (e.g. the object layers when REVERIE finetunes an R2R pretraining) keep
their initialisation, and checkpoint tensors this network lacks are unused. :meth:`WarmStart.load_into` returns
the line that says all of it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
from torch import nn

from bsg.nav.tokenizer import InstructionTokenizer
from bsg.runtime.checkpoint import load_checkpoint
from m3d2.errors import InputError

NAV_PREFIX = "nav."  # the navigator's tensors inside a pretraining checkpoint (PretrainObjective.nav)
SHOWN = 4  # names listed per category in the message


@dataclass(frozen=True)
class WarmStart:
    """The navigator weights, vocabulary and provenance of an ``--init`` checkpoint."""

    path: str
    kind: str  # pretrain | nav
    step: int
    config: dict
    dims: dict
    tokenizer: InstructionTokenizer
    weights: dict[str, torch.Tensor]
    dropped: tuple[str, ...]  # the pretraining heads' tensors
    record: dict  # what the checkpoint records of its stores (bsg.navigator.stores.match_checkpoint reads it)

    def load_into(self, model: nn.Module, config: dict, dims: dict) -> str:
        """Load the shared tensors into ``model`` (built from the run's ``config`` dict and store ``dims``)."""
        own = model.state_dict()
        shared = [k for k in own if k in self.weights]
        bad = [k for k in shared if own[k].shape != self.weights[k].shape]
        if bad:
            k = bad[0]
            raise InputError(
                f"--init {self.path}: {len(bad)} navigator tensors have another shape than in this run (e.g. {k}: "
                f"{tuple(self.weights[k].shape)} in the checkpoint, {tuple(own[k].shape)} here); "
                f"differences: {', '.join(self._differences(config, dims)) or 'none in model / policy / stores'}"
            )
        model.load_state_dict({k: self.weights[k] for k in shared}, strict=False)
        missing = [k for k in own if k not in self.weights]
        unused = [k for k in self.weights if k not in own]
        count = sum(self.weights[k].numel() for k in shared)
        parts = [
            f"init from {self.path} ({self.kind} checkpoint, step {self.step}): loaded {len(shared)} of "
            f"{len(own)} navigator tensors ({count:,} values), the vocabulary of {self.tokenizer.vocab_size}"
        ]
        if self.dropped:
            heads = sorted({k.split(".")[1] if k.count(".") >= 1 else k for k in self.dropped})
            parts.append(f"dropped {len(self.dropped)} pretraining-head tensors ({', '.join(heads)})")
        if missing:
            parts.append(f"{len(missing)} not in the checkpoint, left at their initialisation ({_names(missing)})")
        if unused:
            parts.append(f"{len(unused)} checkpoint tensors unused ({_names(unused)})")
        return "; ".join(parts)

    def _differences(self, config: dict, dims: dict) -> list[str]:
        out = [
            f"{s}.{k} {self.config.get(s, {}).get(k)!r} vs {v!r}"
            for s in ("model", "policy")
            for k, v in config.get(s, {}).items()
            if self.config.get(s, {}).get(k) != v
        ]
        out += [f"store {k} {self.dims.get(k)} vs {v}" for k, v in dims.items() if self.dims.get(k) != v]
        return out


def _names(keys: list[str]) -> str:
    return ", ".join(keys[:SHOWN]) + (f", ... {len(keys) - SHOWN} more" if len(keys) > SHOWN else "")


def read_warm_start(path: str | os.PathLike) -> WarmStart:
    """The navigator part of a ``bsg pretrain`` (kind ``pretrain``) or ``bsg train-nav`` (kind ``nav``) checkpoint."""
    ckpt = load_checkpoint(path)
    kind = ckpt.get("kind", "det")
    state = ckpt["model"]
    if kind == "pretrain":
        weights = {k[len(NAV_PREFIX) :]: v for k, v in state.items() if k.startswith(NAV_PREFIX)}
        dropped = tuple(k for k in state if not k.startswith(NAV_PREFIX))
    elif kind == "nav":
        weights, dropped = dict(state), ()
    else:
        raise InputError(f"--init {path}: a {kind} checkpoint, expected one of 'bsg pretrain' or 'bsg train-nav'")
    return WarmStart(
        path=str(path),
        kind=kind,
        step=int(ckpt.get("step", 0)),
        config=ckpt["config"],
        dims=dict(ckpt["dims"]),
        tokenizer=InstructionTokenizer.from_tokens(ckpt["vocab"]),
        weights=weights,
        dropped=dropped,
        record={k: ckpt[k] for k in ("dims", "stores") if k in ckpt},
    )
