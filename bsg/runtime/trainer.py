"""The training loop shared by the detector and the navigator: steps, logs, validation, checkpoints, budgets, DDP.

A :class:`Task` knows its model's data and losses: :meth:`Task.train_step` computes the loss of the next batch
(the trainer does the backward pass, clipping and the optimiser / scheduler step), :meth:`Task.validate` scores
the model on the validation split (main process only). The :class:`Trainer` owns everything else:

- the JSON-lines + TensorBoard log (every ``log_every`` steps: the mean of each loss term since the last line,
  ``lr``, cumulative training ``wall_s``, plus the task's :meth:`Task.log_fields`);
- validation every ``eval_every`` steps and at the end, one console line each, ``best.pt`` when the selection
  metric improves;
- ``last.pt`` every ``ckpt_every`` steps and at the end, with the RNG states of every process and the log
  accumulator, so :meth:`Trainer.resume` continues the exact loss curve of an uninterrupted run;
- the stop: ``max_steps``, or the wall-clock budget ``max_minutes`` (cumulative over resumes), or with
  ``until_flat`` the plateau (from that step on, the first validation whose best checkpoint lies in the first 80 %
  of the steps: :func:`bsg.runtime.curve.has_flattened`), whichever comes first; a resume may change
  ``max_minutes`` (a run stopped by its budget goes on) and ``until_flat`` (from the resumed step on), and
  ``max_steps`` when the rate is constant after warm-up (``optim.min_lr_ratio`` 1: a finished run is given more
  steps); non-finite losses stop before the update (:class:`NonFiniteLoss`); ``run.json`` records how it stopped;
- under ``torchrun``, logs averaged over the processes and every collective taken by all of them.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import torch
import torch.distributed as dist
from tqdm import tqdm

from bsg.runtime.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from bsg.runtime.curve import has_flattened
from bsg.runtime.distributed import DistInfo, barrier, mean_over_ranks
from bsg.runtime.migrations import Schema
from bsg.runtime.run import RunLog, bar_interval, update_json
from m3d2.errors import InputError


class NonFiniteLoss(RuntimeError):
    """The training loss became NaN or infinite; the run stopped before the optimiser step."""


@dataclass(frozen=True)
class Validation:
    """What :meth:`Task.validate` returns: the logged ``record`` (keys ``val/...``) and the selection metric."""

    record: dict[str, float]
    key: str
    higher_is_better: bool


class Task(Protocol):
    def train_step(self, step: int, autocast: Callable[[], contextlib.AbstractContextManager]) -> tuple:
        """(loss tensor, {name: float}) of the next training batch; ``autocast()`` wraps the forward."""
        ...

    def log_fields(self) -> dict:
        """Extra fields of a training log line (e.g. the epoch)."""
        ...

    def validate(self, step: int) -> Validation | None:
        """Score the model (main process only); None when there is nothing to validate on."""
        ...

    def format_validation(self, record: dict[str, float]) -> str:
        """One console line of a validation record (losses plain, metrics in percent)."""
        ...


@dataclass(frozen=True)
class Schedule:
    """When the loop logs, validates, checkpoints and stops."""

    max_steps: int
    log_every: int
    eval_every: int
    ckpt_every: int
    max_minutes: float = 0.0  # 0: no wall-clock budget
    until_flat: int = 0  # 0: no plateau stop

    @classmethod
    def of(cls, train) -> Schedule:
        """The schedule of a config's ``train`` section (:class:`bsg.runtime.config.TrainConfig`)."""
        return cls(train.max_steps, train.log_every, train.eval_every, train.ckpt_every, train.max_minutes,
                   train.until_flat)


RESUME_FREE = ("train.max_minutes", "train.until_flat")  # fields a --resume may change: where the run stops (the
#   wall-clock budget, the plateau stop from the resumed step on), which no step depends on
CONSTANT_RATE_FREE = ("train.max_steps",)  # and, when the rate is constant after warm-up, the length of the run


def resume_free(config: dict) -> tuple[str, ...]:
    """The fields a ``--resume`` of a run saved with ``config`` may change: ``train.max_minutes`` and
    ``train.until_flat`` always, and
    ``train.max_steps`` when ``optim.min_lr_ratio`` is 1 (warm-up, then a constant rate: no step's rate depends on
    the run's length, so a finished run given more steps continues exactly as one run of that length)."""
    constant = float(config.get("optim", {}).get("min_lr_ratio", 0.0)) == 1.0
    return RESUME_FREE + (CONSTANT_RATE_FREE if constant else ())


def _without_budget(config: dict, free: tuple[str, ...] = RESUME_FREE) -> dict:
    """``config`` less the ``free`` fields: a run stopped by its time budget continues under a longer one exactly as
    one uninterrupted run under that budget (the schedule depends on max_steps, never on the minutes)."""
    out = {s: dict(sec) if isinstance(sec, dict) else sec for s, sec in config.items()}
    for name in free:
        section, key = name.split(".")
        if isinstance(out.get(section), dict):
            out[section].pop(key, None)
    return out


class Trainer:
    """Drive ``task`` with ``optimizer`` / ``scheduler`` on ``model`` (``net`` is its DDP wrapper, or itself)."""

    def __init__(self, *, kind: str, model, net, optimizer, scheduler, task: Task, schedule: Schedule,
                 out: Path, info: DistInfo, config: dict, revision: str, grad_clip: float = 0.0, amp: bool = False,
                 device: torch.device, desc: str = "train", progress: bool = True,
                 echo: Callable[[str], None] = print, extra: dict | None = None, schema: Schema | None = None):
        self.kind, self.model, self.net, self.task = kind, model, net, task
        self.optimizer, self.scheduler, self.schedule = optimizer, scheduler, schedule
        self.out, self.info, self.config, self.revision = Path(out), info, config, revision
        self.grad_clip, self.amp, self.device, self.desc = grad_clip, amp, device, desc
        self.progress, self.echo = progress, echo
        self.extra = extra or {}  # stored in every checkpoint (e.g. the navigator's vocabulary and input sizes)
        self.schema = schema  # upgrades a checkpoint's config saved before fields were added (bsg.runtime.migrations)
        self.step, self.best, self.accum, self.seconds = 0, None, {}, 0.0
        self.resumed = False

    # -- state -----------------------------------------------------------------------------------------------------
    def resume(self, path: Path) -> None:
        """Restore model, optimiser, scheduler, step, best, log accumulator, training time and RNG streams."""
        ckpt = load_checkpoint(path, map_location=self.device, kind=self.kind)
        stored = self.schema.upgrade(ckpt["config"]) if self.schema else ckpt["config"]
        free = resume_free(stored)
        saved, now = _without_budget(stored, free), _without_budget(self.config, free)
        if saved != now:
            diff = sorted(f"{s}.{k}" for s, sec in now.items() if isinstance(sec, dict)
                          for k, v in sec.items() if saved.get(s, {}).get(k) != v)
            steps = "" if CONSTANT_RATE_FREE[0] in free else (
                f"; {CONSTANT_RATE_FREE[0]} too when optim.min_lr_ratio is 1, a constant rate after warm-up")
            raise InputError(f"--resume {path.parent}: the config differs from the one in {path.name} "
                             f"({', '.join(diff) or 'sections'}); resume without changes (only "
                             f"{', '.join(free)} may change{steps})")
        self.model.load_state_dict(ckpt["model"])
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.step, self.best, self.accum = ckpt["step"], ckpt["best"], ckpt["log_accum"]
        self.seconds = float(ckpt.get("train_seconds", 0.0))
        if len(ckpt["rng"]) == self.info.world:
            set_rng_state(ckpt["rng"][self.info.rank])
        else:
            self.echo(f"resume: saved with {len(ckpt['rng'])} processes, now {self.info.world}: "
                      "RNG streams are reseeded")
        self.resumed = True

    def checkpoint(self, path: Path) -> None:
        states = [None] * self.info.world
        if self.info.world > 1:
            dist.all_gather_object(states, rng_state())
        else:
            states = [rng_state()]
        if self.info.is_main:
            save_checkpoint(
                path, kind=self.kind, config=self.config, model=self.model.state_dict(),
                optimizer=self.optimizer.state_dict(), scheduler=self.scheduler.state_dict(), step=self.step,
                best=self.best, rng=states, log_accum=self.accum, git=self.revision, world_size=self.info.world,
                train_seconds=self.seconds, **self.extra,
            )
        barrier(self.info)

    # -- loop ------------------------------------------------------------------------------------------------------
    def autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.amp)

    def _validate(self, log: RunLog, say) -> None:
        improved, info = False, self.info
        if info.is_main:
            result = self.task.validate(self.step)
            if result is not None:
                log.write({"step": self.step, **result.record})
                say(f"val step {self.step}: {self.task.format_validation(result.record)}")
                value = result.record.get(result.key, float("nan"))
                better = (self.best is None or
                          (value > self.best["value"] if result.higher_is_better else value < self.best["value"]))
                if math.isfinite(value) and better:
                    self.best, improved = {"metric": result.key, "value": value, "step": self.step}, True
        if info.world > 1:  # every process takes part in writing the checkpoint and keeps the same ``best``
            box = [self.best, improved]
            dist.broadcast_object_list(box, src=0)
            self.best, improved = box
        if improved:
            self.checkpoint(self.out / "best.pt")

    def _over_budget(self, seconds: float) -> bool:
        s = self.schedule
        over = s.max_minutes > 0 and seconds >= 60.0 * s.max_minutes
        if self.info.world > 1 and s.max_minutes > 0:  # one decision for every process
            flag = torch.tensor([int(over)])
            dist.broadcast(flag, src=0)
            over = bool(flag.item())
        return over

    def _flat(self) -> bool:
        """Whether the plateau stop (``until_flat``) ends the run at this step: a validation step at or past
        ``until_flat`` whose best checkpoint lies in the first 80 % of the steps (the same on every process)."""
        s = self.schedule
        return (s.until_flat > 0 and self.step >= s.until_flat and self.step % s.eval_every == 0
                and self.best is not None and has_flattened(self.best["step"], self.step))

    def fit(self, stop_after: int | None = None) -> dict:
        """Train until ``max_steps``, the time budget, or ``stop_after`` steps (an interruption, for tests)."""
        s, info = self.schedule, self.info
        log = RunLog(self.out, info.is_main, self.step if self.resumed else None)
        bar = tqdm(total=s.max_steps, initial=self.step, desc=self.desc, disable=not (self.progress and info.is_main),
                   mininterval=bar_interval())
        say = bar.write if (self.echo is print and not bar.disable) else self.echo
        end = s.max_steps if stop_after is None else min(stop_after, s.max_steps)
        reason = "max_steps" if end == s.max_steps else "stop_after"
        if self.step >= end:
            reason = "already complete" if self.step >= s.max_steps else reason
        start, base = time.perf_counter(), self.seconds
        if self.step < end and self._over_budget(self.seconds):  # resumed after the budget was spent
            reason, end = "time budget", self.step
        elif self.resumed and self._flat():  # resumed at the plateau (a run grown from a shorter one that reached it)
            reason, end = "flat", self.step
        self.net.train()
        try:  # an error (a corrupt image, a non-finite loss) leaves the bar and the log closed
            while self.step < end:
                loss, values = self.task.train_step(self.step, self.autocast)
                values = mean_over_ranks(values, info)
                if not math.isfinite(values["loss"]):
                    bad = ", ".join(f"{k}={v:.4g}" for k, v in values.items())
                    raise NonFiniteLoss(
                        f"step {self.step + 1}: non-finite loss ({bad}); the run stopped before the update "
                        f"(last checkpoint: {self.out / 'last.pt'}); lower optim.lr or check the data"
                    )
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if self.grad_clip > 0:
                    values["grad_norm"] = float(torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.grad_clip))
                lr = self.optimizer.param_groups[0]["lr"]
                self.optimizer.step()
                self.scheduler.step()
                self.step += 1
                bar.update(1)
                self.seconds = base + time.perf_counter() - start
                over = self._over_budget(self.seconds)
                if over:
                    reason = "time budget"
                for k, v in values.items():
                    self.accum[k] = self.accum.get(k, 0.0) + v
                self.accum["_n"] = self.accum.get("_n", 0.0) + 1
                if self.step % s.log_every == 0 or self.step == s.max_steps or over:
                    n = self.accum.pop("_n")
                    record = {k: v / n for k, v in self.accum.items()}
                    record.update(step=self.step, lr=lr, wall_s=round(self.seconds, 3), **self.task.log_fields())
                    log.write(record)
                    bar.set_postfix(loss=f"{record['loss']:.4f}", refresh=False)
                    self.accum = {}
                if self.step % s.eval_every == 0 or self.step == s.max_steps or over:
                    self._validate(log, say)
                flat = not over and self._flat()
                if flat:
                    reason = "flat"
                if self.step % s.ckpt_every == 0 or self.step == end or over or flat:
                    self.checkpoint(self.out / "last.pt")
                if over or flat:
                    break
        finally:
            bar.close()
            log.close()
        finished = reason in ("max_steps", "time budget", "flat", "already complete")
        if info.is_main:
            update_json(self.out / "run.json", finished=finished, stopped_by=reason, steps=self.step,
                        train_minutes=round(self.seconds / 60, 2), best=self.best)
        summary = {"step": self.step, "best": self.best, "out": str(self.out), "is_main": info.is_main,
                   "stopped_by": reason, "finished": finished, "train_minutes": self.seconds / 60}
        if info.is_main:
            best = "none" if self.best is None else (
                f"{self.task.format_validation({self.best['metric']: self.best['value']})} at step {self.best['step']}")
            say(f"{self.desc}: stopped at step {self.step}/{s.max_steps} ({reason}) after "
                f"{self.seconds / 60:.1f} min of training; best: {best}; run folder {self.out}")
        return summary
