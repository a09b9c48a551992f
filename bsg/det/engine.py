"""Training of the detector: AdamW, warm-up + cosine, clipping, validation by ``m3d2 eval``, on the shared loop.

The loop, the run folder (``config.yaml``, ``run.json``, ``log.jsonl``, ``tb/``, ``last.pt``, ``best.pt``), exact
``--resume``, the time budget and DDP are :mod:`bsg.runtime.trainer`'s; this module builds the model, data and
optimiser and says what one step and one validation are (:class:`DetTask`).
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from bsg.det.config import DetConfig, to_dict, to_yaml
from bsg.det.data import build_dataset, collate
from bsg.det.losses import build_criterion, weighted_total
from bsg.det.model import build_model
from bsg.det.postprocess import postprocess
from bsg.det.predict import predictions_table, to_device
from bsg.runtime.distributed import init_distributed, resolve_device, shutdown
from bsg.runtime.migrations import DETECTOR
from bsg.runtime.precision import run_amp
from bsg.runtime.run import git_revision, write_json
from bsg.runtime.sampler import ResumableSampler
from bsg.runtime.schedule import warmup_cosine_scheduler
from bsg.runtime.trainer import NonFiniteLoss, Schedule, Trainer, Validation
from bsg.runtime.worker_errors import loader_batches
from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic

__all__ = ["NonFiniteLoss", "train", "evaluate", "build_optimizer", "build_scheduler"]


def build_optimizer(cfg: DetConfig, model: torch.nn.Module) -> torch.optim.Optimizer:
    o = cfg.optim
    backbone = [p for n, p in model.named_parameters() if n.startswith("backbone.")]
    rest = [p for n, p in model.named_parameters() if not n.startswith("backbone.")]
    groups = [{"params": rest, "lr": o.lr}, {"params": backbone, "lr": o.lr * o.backbone_lr_mult}]
    return torch.optim.AdamW(groups, lr=o.lr, betas=o.betas, weight_decay=o.weight_decay)


def build_scheduler(cfg: DetConfig, optimizer) -> torch.optim.lr_scheduler.LambdaLR:
    o = cfg.optim
    return warmup_cosine_scheduler(optimizer, o.warmup_steps, cfg.train.max_steps, o.min_lr_ratio)


@torch.no_grad()
def evaluate(model, criterion, weights, loader, device, topk: int, yaw_code: str) -> tuple[dict[str, float], list]:
    """Mean validation loss terms (``val/loss`` is the weighted total) and [(key, Detections)]."""
    model.eval()
    sums: dict[str, float] = {}
    results, batches = [], 0
    for batch in loader_batches(loader):
        b = to_device(batch, device)
        out = model(b["K"], b["cam2ego"], images=b["images"])
        terms = criterion(out, b["targets"], across_ranks=False)
        terms["loss"] = weighted_total(terms, weights)
        for k, v in terms.items():
            sums[f"val/{k}"] = sums.get(f"val/{k}", 0.0) + float(v)
        results += list(zip(b["keys"], postprocess(out["logits"][-1], out["codes"][-1], topk, yaw_code)))
        batches += 1
    model.train()
    return {k: v / max(batches, 1) for k, v in sums.items()}, results


class DetTask:
    """One detector step: the next batch of the epoch's resumable order, bfloat16-autocast forward, float32 losses."""

    def __init__(self, cfg: DetConfig, model, net, criterion, weights, loader, sampler, train_ds, steps_per_epoch,
                 val_loader, evaluator, device):
        self.cfg, self.model, self.net, self.criterion, self.weights = cfg, model, net, criterion, weights
        self.loader, self.sampler, self.train_ds, self.steps_per_epoch = loader, sampler, train_ds, steps_per_epoch
        self.val_loader, self.evaluator, self.device = val_loader, evaluator, device
        self._batches, self.epoch = None, 0

    def _next_batch(self, step: int):
        while True:
            if self._batches is None:
                self.epoch, offset = divmod(step, self.steps_per_epoch)
                self.sampler.set_epoch(self.epoch, offset * self.cfg.train.batch_size)
                self.train_ds.set_epoch(self.epoch)  # before the iterator: worker processes copy the dataset then
                self._batches = loader_batches(self.loader)
            try:
                return next(self._batches)
            except StopIteration:
                self._batches = None

    def train_step(self, step: int, autocast):
        b = to_device(self._next_batch(step), self.device)
        with autocast():
            outputs = self.net(b["K"], b["cam2ego"], images=b["images"])
        terms = self.criterion({k: v.float() for k, v in outputs.items()}, b["targets"])  # losses in float32
        loss = weighted_total(terms, self.weights)
        return loss, {"loss": loss.item(), **{k: v.item() for k, v in terms.items()}}

    def log_fields(self) -> dict:
        return {"epoch": self.epoch}

    def validate(self, step: int) -> Validation | None:
        if self.val_loader is None:
            return None
        m = self.cfg.model
        record, results = evaluate(self.model, self.criterion, self.weights, self.val_loader, self.device, m.topk,
                                   m.yaw_code)
        if self.evaluator is not None:
            record.update({f"val/{k}": v for k, v in self.evaluator(predictions_table(results)).items()})
            return Validation(record, f"val/{self.cfg.train.select_metric}", higher_is_better=True)
        return Validation(record, "val/loss", higher_is_better=False)

    def format_validation(self, record: dict[str, float]) -> str:
        """``loss 1.2345  mAP@0.25 4.97 %  mAR@0.25 14.20 % ...`` (metrics in percent, per-class ones left out)."""
        parts = []
        for k, v in record.items():
            name = k.removeprefix("val/")
            if name == "loss":
                parts.append(f"loss {v:.4f}")
            elif name.startswith(("mAP@", "mAR@")) and "/" not in name:
                parts.append(f"{name} {100 * v:.2f} %")
        return "  ".join(parts)


def train(
    cfg: DetConfig,
    reader,
    out_dir,
    *,
    resume: bool = False,
    evaluator: Callable | None = None,
    stop_after: int | None = None,
    progress: bool = True,
    echo: Callable[[str], None] = print,
) -> dict:
    """Train on ``reader`` (the ``m3d2.shards.ShardReader`` API) into ``out_dir``; returns a summary dict.

    ``evaluator`` maps a predictions table to metrics (see :mod:`bsg.det.validation`); without one,
    best.pt is chosen by validation loss. ``stop_after`` ends the run after that many steps (as an
    interruption would) with a checkpoint, for resume tests. Under ``torchrun`` every process calls this.
    """
    device = resolve_device(cfg.train.device, "train.device")
    info = init_distributed(device)
    out = Path(out_dir)
    if not resume and (out / "last.pt").exists():
        raise InputError(f"--out {out}: already holds a run (last.pt); pass --resume or choose another folder")
    amp, amp_reason = run_amp(cfg.train.amp, device, out / "last.pt" if resume else None)
    cfg = replace(cfg, train=replace(cfg.train, amp=amp))  # the run's config holds the resolved precision
    t = cfg.train

    random.seed(t.seed)
    np.random.seed(t.seed)  # noqa: NPY002 (seed the legacy global for third-party code)
    torch.manual_seed(t.seed)  # identical initial weights on every process
    model = build_model(cfg).to(device)
    criterion, weights = build_criterion(cfg)
    optimizer = build_optimizer(cfg, model)
    scheduler = build_scheduler(cfg, optimizer)
    torch.manual_seed(t.seed + info.rank)  # dropout differs per process
    revision = git_revision()
    schedule = Schedule.of(t)
    trainer = Trainer(kind="det", model=model, net=model, optimizer=optimizer, scheduler=scheduler, task=None,
                      schedule=schedule, out=out, info=info, config=to_dict(cfg), revision=revision,
                      grad_clip=cfg.optim.grad_clip, amp=t.amp, device=device, desc="train-det", progress=progress,
                      echo=echo, schema=DETECTOR)
    if resume:
        trainer.resume(out / "last.pt")
    net = model
    if info.world > 1:
        ids = [device.index] if device.type == "cuda" else None
        net = DistributedDataParallel(model, device_ids=ids, find_unused_parameters=not cfg.loss.aux_loss)
    trainer.net = net

    d = cfg.data
    train_keys = reader.keys(split=d.train_split)
    val_keys = reader.keys(split=d.val_split)
    train_ds = build_dataset(cfg, reader, train_keys, train=True)
    sampler = ResumableSampler(len(train_ds), t.seed, info.rank, info.world)
    steps_per_epoch = sampler.per_rank // t.batch_size
    if steps_per_epoch == 0:
        raise InputError(f"split {d.train_split}: {len(train_keys)} viewpoints, fewer than batch_size x processes")
    # Loaders get their own generators: creating an iterator must not draw from the global RNG.
    loader = DataLoader(train_ds, t.batch_size, sampler=sampler, num_workers=d.num_workers, collate_fn=collate,
                        drop_last=True, generator=torch.Generator().manual_seed(t.seed))
    val_loader = None
    if val_keys and info.is_main:
        val_ds = build_dataset(cfg, reader, val_keys)
        val_loader = DataLoader(val_ds, t.batch_size, shuffle=False, num_workers=d.num_workers, collate_fn=collate,
                                generator=torch.Generator().manual_seed(t.seed))
    trainer.task = DetTask(cfg, model, net, criterion, weights, loader, sampler, train_ds, steps_per_epoch,
                           val_loader, evaluator, device)

    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "config.yaml", to_yaml(cfg))
        write_json(out / "run.json", {
            "git": revision, "world_size": info.world, "device": str(device), "torch": torch.__version__,
            "precision": "bfloat16 autocast" if amp else "float32", "precision_reason": amp_reason,
            "config_version": DETECTOR.version, "max_steps": t.max_steps, "max_minutes": t.max_minutes,
            "train_viewpoints": len(train_keys), "val_viewpoints": len(val_keys),
        })
        echo(f"git {revision}  world {info.world}  device {device}  train {len(train_keys)}  val {len(val_keys)}")
        echo(f"precision: {'bfloat16 autocast' if amp else 'float32'} ({amp_reason}); config: {out / 'config.yaml'}")
        if evaluator is None:
            echo("validation: no m3d2 evaluator, best.pt is chosen by validation loss")
    summary = trainer.fit(stop_after)
    shutdown(info)
    return summary
