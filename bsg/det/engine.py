"""Training loop of the detector: AdamW, warm-up + cosine, clipping, logs, validation, exact resume, DDP.

A run folder holds ``config.yaml`` (resolved config), ``run.json`` (git revision, world size, device),
``log.jsonl`` (one JSON object per logged step and per validation), ``tb/`` (TensorBoard), ``last.pt``
(every ``ckpt_every`` steps and at the end) and ``best.pt`` (best validation score). ``resume=True``
continues from ``last.pt``: model, optimiser, scheduler, RNG states of every process, the log accumulator
and the position in the epoch's sample order are restored, so the loss curve is the uninterrupted one.
"""

from __future__ import annotations

import functools
import json
import math
import random
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader
from tqdm import tqdm

from bsg.det.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from bsg.det.config import DetConfig, to_dict, to_yaml
from bsg.det.data import ResumableSampler, build_dataset, collate
from bsg.det.distributed import barrier, init_distributed, mean_over_ranks, resolve_device, shutdown
from bsg.det.losses import build_criterion, weighted_total
from bsg.det.model import build_model
from bsg.det.postprocess import postprocess
from bsg.det.predict import predictions_table, to_device
from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic


class NonFiniteLoss(RuntimeError):
    """The training loss became NaN or infinite; the run stopped before the optimiser step."""


def git_revision() -> str:
    """``git rev-parse HEAD`` of the source tree (``+dirty`` with local changes), or ``unknown``."""
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def warmup_cosine(step: int, warmup: int, total: int, min_ratio: float) -> float:
    """LR factor: linear from 1/warmup to 1 over ``warmup`` steps, then cosine down to ``min_ratio``."""
    if step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


def build_optimizer(cfg: DetConfig, model: torch.nn.Module) -> torch.optim.Optimizer:
    o = cfg.optim
    backbone = [p for n, p in model.named_parameters() if n.startswith("backbone.")]
    rest = [p for n, p in model.named_parameters() if not n.startswith("backbone.")]
    groups = [{"params": rest, "lr": o.lr}, {"params": backbone, "lr": o.lr * o.backbone_lr_mult}]
    return torch.optim.AdamW(groups, lr=o.lr, betas=o.betas, weight_decay=o.weight_decay)


def build_scheduler(cfg: DetConfig, optimizer) -> torch.optim.lr_scheduler.LambdaLR:
    o = cfg.optim
    factor = functools.partial(
        warmup_cosine, warmup=o.warmup_steps, total=cfg.train.max_steps, min_ratio=o.min_lr_ratio
    )
    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


@torch.no_grad()
def evaluate(model, criterion, weights, loader, device, topk: int, yaw_code: str) -> tuple[dict[str, float], list]:
    """Mean validation loss terms (``val/loss`` is the weighted total) and [(key, Detections)]."""
    model.eval()
    sums: dict[str, float] = {}
    results, batches = [], 0
    for batch in loader:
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


class RunLog:
    """``log.jsonl`` + TensorBoard, written by the main process only."""

    def __init__(self, out: Path, enabled: bool, resume_step: int | None):
        self.enabled, self.path = enabled, out / "log.jsonl"
        self.tb = None
        if not enabled:
            return
        if resume_step is None:
            write_text_atomic(self.path, "")
        elif self.path.exists():  # drop what was logged after the checkpoint we resume from
            lines = [ln for ln in self.path.read_text().splitlines() if ln and json.loads(ln)["step"] <= resume_step]
            write_text_atomic(self.path, "".join(ln + "\n" for ln in lines))
        from torch.utils.tensorboard import SummaryWriter

        self.tb = SummaryWriter(str(out / "tb"), purge_step=resume_step)

    def write(self, record: dict) -> None:
        if not self.enabled:
            return
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")
        for k, v in record.items():
            if k != "step" and isinstance(v, float):
                self.tb.add_scalar(k if "/" in k else f"train/{k}", v, record["step"])
        self.tb.flush()

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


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
    device = resolve_device(cfg.train.device)
    info = init_distributed(device)
    out = Path(out_dir)
    t = cfg.train
    if not resume and (out / "last.pt").exists():
        raise InputError(f"--out {out}: already holds a run (last.pt); pass --resume or choose another folder")

    random.seed(t.seed)
    np.random.seed(t.seed)  # noqa: NPY002 (seed the legacy global for third-party code)
    torch.manual_seed(t.seed)  # identical initial weights on every process
    model = build_model(cfg).to(device)
    criterion, weights = build_criterion(cfg)
    optimizer = build_optimizer(cfg, model)
    scheduler = build_scheduler(cfg, optimizer)
    torch.manual_seed(t.seed + info.rank)  # dropout differs per process
    step, best, accum = 0, None, {}
    if resume:
        ckpt = load_checkpoint(out / "last.pt", map_location=device)
        if ckpt["config"] != to_dict(cfg):
            raise InputError(f"--resume {out}: the config differs from the one in last.pt (resume without changes)")
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        step, best, accum = ckpt["step"], ckpt["best"], ckpt["log_accum"]
        if len(ckpt["rng"]) == info.world:
            set_rng_state(ckpt["rng"][info.rank])
        else:
            echo(f"resume: saved with {len(ckpt['rng'])} processes, now {info.world}: RNG streams are reseeded")
    net = model
    if info.world > 1:
        ids = [device.index] if device.type == "cuda" else None
        net = DistributedDataParallel(model, device_ids=ids, find_unused_parameters=not cfg.loss.aux_loss)

    d, m = cfg.data, cfg.model
    train_keys = reader.keys(split=d.train_split)
    val_keys = reader.keys(split=d.val_split)
    train_ds = build_dataset(cfg, reader, train_keys, train=True)
    sampler = ResumableSampler(len(train_ds), t.seed, info.rank, info.world)
    steps_per_epoch = sampler.per_rank // t.batch_size
    if steps_per_epoch == 0:
        raise InputError(f"split {d.train_split}: {len(train_keys)} viewpoints, fewer than batch_size x processes")
    # Loaders get their own generators: creating an iterator must not draw from the global RNG.
    loader_rng = torch.Generator().manual_seed(t.seed)
    loader = DataLoader(
        train_ds,
        t.batch_size,
        sampler=sampler,
        num_workers=d.num_workers,
        collate_fn=collate,
        drop_last=True,
        generator=loader_rng,
    )
    val_loader = None
    if val_keys and info.is_main:
        val_ds = build_dataset(cfg, reader, val_keys)
        val_loader = DataLoader(
            val_ds,
            t.batch_size,
            shuffle=False,
            num_workers=d.num_workers,
            collate_fn=collate,
            generator=torch.Generator().manual_seed(t.seed),
        )

    revision = git_revision()
    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "config.yaml", to_yaml(cfg))
        run_info = {
            "git": revision,
            "world_size": info.world,
            "device": str(device),
            "torch": torch.__version__,
            "train_viewpoints": len(train_keys),
            "val_viewpoints": len(val_keys),
        }
        write_text_atomic(out / "run.json", json.dumps(run_info, indent=2) + "\n")
        echo(f"git {revision}  world {info.world}  device {device}  train {len(train_keys)}  val {len(val_keys)}")
        echo(to_yaml(cfg).rstrip())
        if evaluator is None:
            echo("validation: m3d2 eval unavailable, best.pt is chosen by validation loss")
    log = RunLog(out, info.is_main, step if resume else None)

    def checkpoint(path: Path) -> None:
        states = [None] * info.world
        if info.world > 1:
            dist.all_gather_object(states, rng_state())
        else:
            states = [rng_state()]
        if info.is_main:
            save_checkpoint(
                path,
                config=to_dict(cfg),
                model=model.state_dict(),
                optimizer=optimizer.state_dict(),
                scheduler=scheduler.state_dict(),
                step=step,
                best=best,
                rng=states,
                log_accum=accum,
                git=revision,
                world_size=info.world,
            )
        barrier(info)

    def validate() -> None:
        nonlocal best
        improved = False
        if info.is_main and val_loader is not None:
            record, results = evaluate(model, criterion, weights, val_loader, device, m.topk, m.yaw_code)
            if evaluator is not None:
                record.update({f"val/{k}": v for k, v in evaluator(predictions_table(results)).items()})
            key = f"val/{t.select_metric}" if evaluator is not None else "val/loss"
            value = record.get(key, float("nan"))
            log.write({"step": step, **record})
            if math.isfinite(value) and (
                best is None or (value > best["value"] if evaluator is not None else value < best["value"])
            ):
                best, improved = {"metric": key, "value": value, "step": step}, True
        if info.world > 1:  # every process takes part in writing the checkpoint and keeps the same ``best``
            box = [best, improved]
            dist.broadcast_object_list(box, src=0)
            best, improved = box
        if improved:
            checkpoint(out / "best.pt")

    bar = tqdm(total=t.max_steps, initial=step, desc="train-det", disable=not (progress and info.is_main))
    end = t.max_steps if stop_after is None else min(stop_after, t.max_steps)
    start_time = time.perf_counter()
    net.train()
    while step < end:
        epoch, offset = divmod(step, steps_per_epoch)
        sampler.set_epoch(epoch, offset * t.batch_size)
        train_ds.set_epoch(epoch)  # before the iterator: worker processes copy the dataset when it is created
        for batch in loader:
            b = to_device(batch, device)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=t.amp):
                outputs = net(b["K"], b["cam2ego"], images=b["images"])
            terms = criterion({k: v.float() for k, v in outputs.items()}, b["targets"])  # losses in float32
            loss = weighted_total(terms, weights)
            values = mean_over_ranks({"loss": loss.item(), **{k: v.item() for k, v in terms.items()}}, info)
            if not math.isfinite(values["loss"]):
                bad = ", ".join(f"{k}={v:.4g}" for k, v in values.items())
                raise NonFiniteLoss(
                    f"step {step + 1}: non-finite loss ({bad}); the run stopped before the update "
                    f"(last checkpoint: {out / 'last.pt'}); lower optim.lr or check the data"
                )
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.optim.grad_clip > 0:
                values["grad_norm"] = float(torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.optim.grad_clip))
            lr = optimizer.param_groups[0]["lr"]
            optimizer.step()
            scheduler.step()
            step += 1
            bar.update(1)
            for k, v in values.items():
                accum[k] = accum.get(k, 0.0) + v
            accum["_n"] = accum.get("_n", 0.0) + 1
            if step % t.log_every == 0 or step == t.max_steps:
                n = accum.pop("_n")
                record = {k: v / n for k, v in accum.items()}
                record.update(step=step, epoch=epoch, lr=lr, wall_s=round(time.perf_counter() - start_time, 3))
                log.write(record)
                bar.set_postfix(loss=f"{record['loss']:.4f}")
                accum = {}
            if step % t.eval_every == 0 or step == t.max_steps:
                validate()
            if step % t.ckpt_every == 0 or step == end:
                checkpoint(out / "last.pt")
            if step >= end:
                break
    bar.close()
    log.close()
    shutdown(info)
    return {"step": step, "best": best, "out": str(out), "is_main": info.is_main}
