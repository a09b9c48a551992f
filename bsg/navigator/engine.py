"""Finetuning and evaluation of the navigator on the shared loop (:mod:`bsg.runtime.trainer`).

One optimiser step = one batch of training episodes run twice through the environment: teacher forcing (the
demonstrator's actions) and student forcing (actions sampled from the policy, each step supervised by the
demonstrator), ``L = tf_weight * L_TF + sf_weight * L_SF (+ og_weight * L_OG on REVERIE)`` (supplementary Eq. 15-16;
``branch_weight`` adds the branches' own scores' losses). Validation runs the greedy policy on the validation split
and scores it with the official metrics; ``best.pt`` maximises SR + SPL (R2R, R4R) or SPL (REVERIE), as the paper
selects.

Under ``torchrun`` (gloo on the CPU, nccl on GPUs) every process runs ``train.batch_size`` episodes per step, drawn
by the runtime's :class:`~bsg.runtime.sampler.ResumableSampler` (process ``r`` of ``W`` takes every ``W``-th episode
of the epoch's permutation, so one step of ``W`` processes sees the episodes one process would see with a batch of
``W x train.batch_size``, exactly so when the number of training episodes is a multiple of ``W``: otherwise the
sampler pads each epoch by wrap-around), and :class:`~torch.nn.parallel.DistributedDataParallel` averages the
gradients: the loss is a mean over episodes, so the update is the one of the global batch
(``find_unused_parameters``: a branch's parameters may get no gradient in a step, e.g. the BEV update when every
episode stops at once). Only process 0 validates, logs and writes checkpoints; every checkpoint keeps every
process's RNG streams, so ``--resume`` with the same process count continues exactly. Student forcing samples its
actions from each process's own stream (seed + rank), so a run over W processes follows a different random
trajectory than one process with the global batch; with ``loss.sf_weight=0`` and no dropout the two agree to float
rounding (tests/test_navigator.py).
"""

from __future__ import annotations

import os
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from bsg.nav.data import Episode, get_spec, load_episodes
from bsg.nav.env import NavEnv
from bsg.nav.evaluate import evaluate
from bsg.nav.submission import parse_submission
from bsg.nav.tokenizer import InstructionTokenizer, build_tokenizer
from bsg.nav.world import NavWorld
from bsg.navigator.agent import Agent, Stores
from bsg.navigator.config import NavConfig, from_dict, to_dict, to_yaml
from bsg.navigator.model import Navigator
from bsg.navigator.stores import match_checkpoint, store_signature
from bsg.navigator.warm_start import read_warm_start
from bsg.runtime.checkpoint import load_checkpoint
from bsg.runtime.distributed import init_distributed, resolve_device, shutdown
from bsg.runtime.migrations import NAVIGATOR
from bsg.runtime.precision import run_amp
from bsg.runtime.run import git_revision, provenance_path, removed_on_failure, write_json
from bsg.runtime.sampler import ResumableSampler
from bsg.runtime.schedule import warmup_cosine_scheduler
from bsg.runtime.trainer import Schedule, Trainer, Validation
from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic

METRIC_LABELS = {
    "sr": "SR",
    "spl": "SPL",
    "osr": "OSR",
    "ne": "NE",
    "tl": "TL",
    "ndtw": "nDTW",
    "sdtw": "SDTW",
    "cls": "CLS",
    "rgs": "RGS",
    "rgspl": "RGSPL",
}


def select_key(cfg: NavConfig, dataset: str) -> str:
    if cfg.train.select_metric != "auto":
        return cfg.train.select_metric
    return "spl" if get_spec(dataset).object_goal else "sr+spl"


def budget_of(cfg: NavConfig, dataset: str) -> int:
    """Actions per episode: policy.max_actions times the dataset's path factor (R4R's paths are twice as long)."""
    return cfg.policy.max_actions * get_spec(dataset).path_factor


def build_agent(model: Navigator, cfg: NavConfig, world: NavWorld, dataset: str, tokenizer, stores: Stores,
                device) -> Agent:
    """The :class:`Agent` that runs ``model`` on ``dataset``: its action budget (:func:`budget_of`, the environment
    allowing one more action: the return to the best stop node) and demonstrator (the dataset's ``TaskSpec``)."""
    budget = budget_of(cfg, dataset)
    return Agent(model, cfg, NavEnv(world, max_actions=budget + 1), tokenizer, stores, device,
                 get_spec(dataset).follows_path, budget)


def training_episodes(world: NavWorld, dataset: str, cfg: NavConfig) -> list[Episode]:
    episodes = load_episodes(world, dataset, cfg.data.train_split)
    aug = world.paths.task(get_spec(dataset).file_prefix, "train_aug")
    if cfg.data.use_aug and aug.exists():
        episodes += load_episodes(world, dataset, "train_aug")
    return episodes


def run_episodes(world: NavWorld, dataset: str, cfg: NavConfig, processes: int) -> tuple[list[Episode], list[Episode]]:
    """The training episodes (at least one batch on every process) and the validation episodes of a run."""
    episodes = training_episodes(world, dataset, cfg)
    if len(episodes) < cfg.train.batch_size * processes:
        raise InputError(
            f"{dataset} {cfg.data.train_split}: {len(episodes)} instructions, fewer than the batch "
            f"({cfg.train.batch_size} x {processes} processes)"
        )
    val_episodes = load_episodes(world, dataset, cfg.data.val_split)
    if cfg.data.val_episodes:
        val_episodes = val_episodes[: cfg.data.val_episodes]
    return episodes, val_episodes


def seed_all(seed: int) -> None:
    """Seed Python's, numpy's legacy global and torch's generators (model initialisation draws from them)."""
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002 (seed the legacy global for third-party code)
    torch.manual_seed(seed)


def adam_with_schedule(params, o, max_steps: int):
    """Adam with the optim section's rate and weight decay, and its warm-up + cosine schedule over ``max_steps``."""
    optimizer = torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)
    return optimizer, warmup_cosine_scheduler(optimizer, o.warmup_steps, max_steps, o.min_lr_ratio)


def build_navigator(cfg: NavConfig, vocab_size: int, dims: dict) -> Navigator:
    return Navigator(
        cfg, vocab_size, dims.get("bev", 0), dims.get("pano", 0), dims.get("objects", 0), dims.get("cells", 121)
    )


def store_dims(stores: Stores) -> dict:
    dims = {}
    if stores.bev is not None:
        dims["bev"] = int(stores.bev.get(*next(iter(stores.bev.keys()))).shape[-1])
        dims["cells"] = int(np.asarray(stores.bev.cell_centres).shape[0])
    if stores.pano is not None:
        dims["pano"] = int(stores.pano.get(*next(iter(stores.pano.keys()))).shape[-1])
    if stores.objects is not None:
        dims["objects"] = int(stores.objects.feature_shape[-1])
    return dims


def check_stores(cfg: NavConfig, dataset: str, stores: Stores) -> None:
    branch = cfg.policy.branch
    if branch in ("full", "bsg") and stores.bev is None:
        raise InputError(f"policy.branch {branch} needs a BEV store (--bev, written by 'bsg extract-bev')")
    if branch in ("full", "pano") and stores.pano is None:
        raise InputError(f"policy.branch {branch} needs a panoramic store (--pano, written by 'bsg extract-pano')")


def score(world, dataset, episodes, entries) -> dict[str, float]:
    spec = get_spec(dataset)
    preds = parse_submission(entries, objects=spec.object_goal)
    summary, _ = evaluate(world, episodes, preds, objects=spec.object_goal)
    summary["sr+spl"] = summary["sr"] + summary["spl"]
    return summary


def run_policy(agent: Agent, episodes: list[Episode], batch_size: int = 16, object_goal: bool = False) -> list[dict]:
    """Greedy rollouts of every episode; submission entries in episode order. With ``object_goal`` (REVERIE) every
    entry carries ``predObjId``: -1 where the agent grounds no object (no object store: navigation only, so
    ``eval-nav`` scores SR / SPL and RGS 0)."""
    entries = []
    was_training = agent.model.training
    agent.model.eval()
    with torch.no_grad():
        for i in range(0, len(episodes), batch_size):
            entries += agent.rollout(episodes[i : i + batch_size], "argmax")["entries"]
    agent.model.train(was_training)
    if object_goal:
        entries = [{**e, "predObjId": e.get("predObjId", -1)} for e in entries]
    return entries


class NavObjective(nn.Module):
    """The finetuning loss of one batch (teacher + student forcing rollouts, see the module docstring) as a module,
    so that :class:`~torch.nn.parallel.DistributedDataParallel` can wrap it: its ``forward`` is where the rollouts
    call the navigator (``model``, its only parameters)."""

    def __init__(self, model: Navigator, agent: Agent, cfg: NavConfig, object_goal: bool):
        super().__init__()
        self.model, self.agent, self.cfg, self.object_goal = model, agent, cfg, object_goal

    def forward(self, batch: list[Episode], autocast) -> tuple[torch.Tensor, dict[str, float]]:
        lw = self.cfg.loss
        tf, sf = self.agent.rollouts(batch, ("teacher", "sample"), autocast)  # one batch of 2 x len(batch)
        loss = (
            lw.tf_weight * (tf["loss"] + lw.branch_weight * tf["branch_loss"])
            + lw.sf_weight * (sf["loss"] + lw.branch_weight * sf["branch_loss"])
            + lw.og_weight * (tf["og_loss"] + sf["og_loss"])
        )
        values = {
            "loss": loss.item(),
            "loss_tf": tf["loss"].item(),
            "loss_sf": sf["loss"].item(),
            "steps_sf": sf["steps"] / len(batch),
        }
        if self.object_goal:
            values["loss_og"] = (tf["og_loss"] + sf["og_loss"]).item()
        return loss, values


class NavTask:
    """One step of finetuning (teacher + student forcing) and greedy validation; see the module docstring.

    ``net`` computes a batch's loss: the :class:`NavObjective` of ``agent``, or its DDP wrapper under torchrun."""

    def __init__(
        self, cfg, dataset, agent: Agent, val_agent: Agent | None, episodes, val_episodes, sampler, world, net=None
    ):
        self.cfg, self.dataset, self.agent, self.val_agent = cfg, dataset, agent, val_agent
        self.episodes, self.val_episodes, self.sampler, self.world = episodes, val_episodes, sampler, world
        self.net = net if net is not None else NavObjective(agent.model, agent, cfg, get_spec(dataset).object_goal)
        self.per_epoch = max(1, sampler.per_rank // cfg.train.batch_size)
        self._order, self.epoch = None, 0

    def _batch(self, step: int) -> list[Episode]:
        while True:
            if self._order is None:
                self.epoch, offset = divmod(step, self.per_epoch)
                self.sampler.set_epoch(self.epoch, offset * self.cfg.train.batch_size)
                self._order = iter(list(self.sampler))
            idx = [i for _, i in zip(range(self.cfg.train.batch_size), self._order)]
            if len(idx) == self.cfg.train.batch_size:
                return [self.episodes[i] for i in idx]
            self._order = None

    def train_step(self, step: int, autocast):
        return self.net(self._batch(step), autocast)

    def log_fields(self) -> dict:
        return {"epoch": self.epoch}

    def validate(self, step: int) -> Validation | None:
        if self.val_agent is None or not self.val_episodes:
            return None
        entries = run_policy(self.val_agent, self.val_episodes, object_goal=get_spec(self.dataset).object_goal)
        summary = score(self.world, self.dataset, self.val_episodes, entries)
        return Validation(
            {f"val/{k}": v for k, v in summary.items()},
            f"val/{select_key(self.cfg, self.dataset)}",
            higher_is_better=True,
        )

    def format_validation(self, record: dict[str, float]) -> str:
        parts = []
        for k, v in record.items():
            name = k.removeprefix("val/")
            if name in ("tl", "ne"):
                parts.append(f"{METRIC_LABELS[name]} {v:.2f} m")
            elif name in METRIC_LABELS:
                parts.append(f"{METRIC_LABELS[name]} {100 * v:.2f} %")
            elif name == "sr+spl":
                parts.append(f"SR+SPL {100 * v:.2f}")
        return "  ".join(parts)


def make_tokenizer(cfg: NavConfig, episodes: list[Episode]) -> InstructionTokenizer:
    return build_tokenizer(cfg.model.vocab_file or None, [ep.instruction for ep in episodes], cfg.model.vocab_size)


def warn_long_instructions(tokenizer: InstructionTokenizer, cfg: NavConfig, groups: dict[str, list], echo) -> None:
    """Echo one warning per group of episodes (``{"train": [...]}``) whose instructions are longer than
    ``model.max_text_len`` tokens: train-nav, pretrain and navigate read them cut."""
    for name, episodes in groups.items():
        texts = [ep.instruction for ep in episodes]
        note = tokenizer.truncation_note(texts, cfg.model.max_text_len, f"{name} instructions")
        if note:
            echo(note)


def write_run_files(out: Path, cfg, tokenizer: InstructionTokenizer, *, revision: str, info, device, dataset: str,
                    precision: tuple[bool, str], sizes: tuple[int, int], store_paths: dict | None, **extra) -> None:
    """The main process's record of a navigator or pretraining run that starts or resumes: ``config.yaml``, the
    vocabulary and ``run.json`` (what ran where, the precision and why, the budget, the instruction counts, the
    stores relative to ``out``, the config's schema version, and the run's ``extra`` fields)."""
    (amp, amp_reason), (n_train, n_val) = precision, sizes
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", to_yaml(cfg))
    tokenizer.save(out)
    record = {
        "git": revision,
        "world_size": info.world,
        "device": str(device),
        "torch": torch.__version__,
        "dataset": dataset,
        "precision": "bfloat16 autocast" if amp else "float32",
        "precision_reason": amp_reason,
        "config_version": NAVIGATOR.version,
        "max_steps": cfg.train.max_steps,
        "max_minutes": cfg.train.max_minutes,
        "train_instructions": n_train,
        "val_instructions": n_val,
        "stores": {k: provenance_path(v, out) for k, v in (store_paths or {}).items()},
    }
    write_json(out / "run.json", record | extra)


def train(
    cfg: NavConfig,
    data: str | os.PathLike,
    dataset: str,
    stores: Stores,
    out_dir,
    *,
    resume: bool = False,
    init: str | None = None,
    stop_after: int | None = None,
    progress: bool = True,
    echo=print,
    store_paths: dict | None = None,
) -> dict:
    """Finetune a navigator on ``dataset`` of the world ``data`` into ``out_dir``; returns the trainer's summary."""
    threads = torch.get_num_threads()
    if cfg.train.threads:
        torch.set_num_threads(cfg.train.threads)
    try:
        with removed_on_failure(out_dir):  # no stub run folder left by a run that fails before its checkpoint
            return _train(cfg, data, dataset, stores, out_dir, resume=resume, init=init, stop_after=stop_after,
                          progress=progress, echo=echo, store_paths=store_paths)
    finally:
        torch.set_num_threads(threads)


def _train(cfg, data, dataset, stores, out_dir, *, resume, init, stop_after, progress, echo, store_paths) -> dict:
    device = resolve_device(cfg.train.device)
    info = init_distributed(device)
    out = Path(out_dir)
    if not resume and (out / "last.pt").exists():
        raise InputError(f"--out {out}: already holds a run (last.pt); pass --resume or choose another folder")
    check_stores(cfg, dataset, stores)
    if resume and (out / "last.pt").is_file():
        match_checkpoint(stores, load_checkpoint(out / "last.pt", kind="nav"), f"--resume {out}", out / "last.pt")
    start = read_warm_start(init) if init else None  # --init: its navigator weights and its vocabulary
    if start is not None:
        match_checkpoint(stores, start.record, f"--init {init}", init)
    amp, amp_reason = run_amp(cfg.train.amp, device, out / "last.pt" if resume else None, kind="nav")
    cfg = replace(cfg, train=replace(cfg.train, amp=amp))
    t = cfg.train
    spec = get_spec(dataset)
    world = NavWorld(data)
    episodes, val_episodes = run_episodes(world, dataset, cfg, info.world)
    tokenizer = start.tokenizer if start is not None else make_tokenizer(cfg, episodes)
    if info.is_main:
        warn_long_instructions(tokenizer, cfg, {"train": episodes, "validation": val_episodes}, echo)
    if spec.object_goal and stores.objects is None:
        echo("REVERIE without an object store (--objects): navigation only, predObjId -1 (RGS and RGSPL 0)")

    seed_all(t.seed)
    dims = store_dims(stores)
    model = build_navigator(cfg, tokenizer.vocab_size, dims).to(device)
    if start is not None:  # a bsg pretrain or bsg train-nav checkpoint (bsg.navigator.warm_start)
        echo(start.load_into(model, to_dict(cfg), dims))
    o = cfg.optim
    optimizer, scheduler = adam_with_schedule(model.parameters(), o, t.max_steps)
    torch.manual_seed(t.seed + info.rank)
    revision = git_revision()
    extra = {"dataset": dataset, "vocab": tokenizer.vocab(), "dims": dims, "stores": store_signature(stores)}
    trainer = Trainer(
        kind="nav",
        model=model,
        net=None,
        optimizer=optimizer,
        scheduler=scheduler,
        task=None,
        schedule=Schedule.of(t),
        out=out,
        info=info,
        config=to_dict(cfg),
        revision=revision,
        grad_clip=o.grad_clip,
        amp=amp,
        device=device,
        desc="train-nav",
        progress=progress,
        echo=echo,
        extra=extra,
        schema=NAVIGATOR,
    )
    if resume:
        trainer.resume(out / "last.pt")
    agent = build_agent(model, cfg, world, dataset, tokenizer, stores, device)
    val_agent = build_agent(model, cfg, world, dataset, tokenizer, stores, device) if info.is_main else None
    sampler = ResumableSampler(len(episodes), t.seed, info.rank, info.world)
    net = NavObjective(model, agent, cfg, spec.object_goal)
    if info.world > 1:  # after resume: every process starts from the same weights (DDP also broadcasts rank 0's)
        net = DistributedDataParallel(net, find_unused_parameters=True)
    trainer.net = net
    trainer.task = NavTask(cfg, dataset, agent, val_agent, episodes, val_episodes, sampler, world, net)
    if info.is_main:
        write_run_files(out, cfg, tokenizer, revision=revision, info=info, device=device, dataset=dataset,
                        precision=(amp, amp_reason), sizes=(len(episodes), len(val_episodes)), store_paths=store_paths,
                        init=provenance_path(init, out) if init else None,
                        parameters=sum(p.numel() for p in model.parameters()))
        echo(
            f"git {revision}  world {info.world}  device {device}  {dataset}: train {len(episodes)}  "
            f"val {len(val_episodes)} instructions  parameters {sum(p.numel() for p in model.parameters()):,}"
        )
        echo(f"precision: {'bfloat16 autocast' if amp else 'float32'} ({amp_reason}); config: {out / 'config.yaml'}")
    summary = trainer.fit(stop_after)
    shutdown(info)
    return summary


def load_navigator(path: str | os.PathLike, device="cpu") -> tuple[Navigator, NavConfig, InstructionTokenizer, dict]:
    """(model in eval mode, config, tokenizer, checkpoint) of a ``bsg train-nav`` checkpoint."""
    ckpt = load_checkpoint(path, kind="nav")
    cfg = from_dict(NAVIGATOR.upgrade(ckpt["config"]), f"{path}:config")
    tokenizer = InstructionTokenizer.from_tokens(ckpt["vocab"])
    model = build_navigator(cfg, tokenizer.vocab_size, ckpt["dims"])
    model.load_state_dict(ckpt["model"])
    return model.to(device).eval(), cfg, tokenizer, ckpt
