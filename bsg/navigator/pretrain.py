"""Pretraining of the BSG navigator (``bsg pretrain``, supplementary "Pretraining Objectives") on the shared loop.

A sample is (instruction, BSG at step t, topological map at step t) of a ground-truth trajectory: the reference
path is replayed (teacher forcing, :func:`walk_reference`) through the finetuning agent's own map and input
assembly (:class:`~bsg.navigator.agent.Agent`), the walk stops at a step t drawn per episode
(:func:`~bsg.navigator.pretrain_targets.sample_steps`), and :meth:`Navigator.step` runs once on the inputs of step
t. One task per mini-batch, drawn with the configured ratios (paper: MLM:MRC:SAP-PM:OG = 1:1:1:1) from the step
number, so every process of a DDP run and a resumed run draw the same task:

- ``mlm``: 15 % of the word tokens masked (:func:`~bsg.navigator.pretrain_targets.mask_words`); the masked text
  runs through the text encoder and the whole step; per branch the words then attend to that branch's
  cross-modal outputs (panoramic: local + global encoder tokens; BSG: graph + grid encoder tokens), a
  LXMERT-style language readout (DUET reads its MLM the same way), the two branches' word embeddings are
  averaged (paper) and a softmax over the vocabulary (decoder tied to the word embeddings) predicts the original
  tokens: cross-entropy over the masked tokens.
- ``mrc``: panoramic branch only (paper). Target: the real label distribution of a view, the normalised histogram
  of the 17 classes of the object-store objects whose direction is nearest that view
  (:func:`~bsg.navigator.pretrain_targets.view_labels`); 15 % of the labelled views of the current viewpoint
  (at least one where there is one) get a zero feature (DUET's masking), and an FFN on the local encoder's output
  of each masked view predicts the distribution: KL(target || prediction), averaged over masked views. On REVERIE
  the object tokens are left out of MRC steps (they would show the masked views' objects).
- ``sap``: single-step action prediction against the pseudo-interactive demonstrator of finetuning
  (:func:`~bsg.navigator.agent.demonstrator_target`: on an R2R / REVERIE reference path the next reference
  viewpoint, or stop at the goal): L_SAP is the cross-entropy of the panoramic branch's map-space scores, L_SAP-PM
  the cross-entropy of the BSG branch's plus ``pm_weight * (y - p)^2``, ``p = sigmoid(FFN([graph stop token,
  grid stop token]))`` the progress monitor and ``y`` the normalised remaining distance to the goal
  (:func:`~bsg.navigator.pretrain_targets.progress_target`); the task's loss is
  ``sap_balance * L_SAP + (1 - sap_balance) * L_SAP-PM`` (paper: 0.5). With one branch only its own term counts
  (``policy.branch=pano`` monitors progress on the panoramic global / local stop tokens).
- ``og`` (REVERIE): at the goal viewpoint, the cross-entropy of the navigator's object scores (the two branches'
  averaged, as the model computes them) against the target object; samples whose goal viewpoint's object store
  lacks the target are left out.

Losses are means over their units (masked tokens, masked views, samples) and are returned as named, unweighted
terms; :func:`weigh` applies the weights in one place. Every log line carries, per task, the mean of its terms
and its accuracy over the task's batches since the previous line (``loss_<task>``, ``acc_<task>``,
``batches_<task>``), and the console gets one line per task. Validation runs every task on the first
``data.val_episodes`` validation episodes with fixed draws and selects ``best.pt`` by ``val/acc_sap``. The
checkpoint (kind ``pretrain``) holds the navigator under ``nav.`` and the heads under ``heads.``;
``bsg train-nav --init`` loads the former (:mod:`bsg.navigator.warm_start`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from bsg.nav.data import Episode, get_spec
from bsg.nav.env import NavObservation
from bsg.nav.tokenizer import MASK, SPECIAL_TOKENS, InstructionTokenizer
from bsg.nav.world import NavWorld
from bsg.navigator.agent import Agent, Stores, demonstrator_target
from bsg.navigator.engine import (
    NavTask,
    adam_with_schedule,
    build_agent,
    build_navigator,
    check_stores,
    make_tokenizer,
    run_episodes,
    seed_all,
    store_dims,
    warn_long_instructions,
    write_run_files,
)
from bsg.navigator.model import Navigator, TextMemory
from bsg.navigator.pretrain_config import PretrainConfig
from bsg.navigator.pretrain_heads import EncoderTap, PretrainHeads, branch_tokens
from bsg.navigator.pretrain_targets import IGNORE, NUM_CLASSES, mask_words, progress_target, sample_steps, view_labels
from bsg.navigator.stores import match_checkpoint, store_signature
from bsg.navigator.topomap import FeatureBank, TopoMap
from bsg.runtime.checkpoint import load_checkpoint
from bsg.runtime.config import to_dict
from bsg.runtime.distributed import init_distributed, mean_over_ranks, resolve_device, shutdown
from bsg.runtime.migrations import NAVIGATOR
from bsg.runtime.precision import run_amp
from bsg.runtime.run import git_revision, removed_on_failure
from bsg.runtime.sampler import ResumableSampler
from bsg.runtime.trainer import Schedule, Trainer, Validation
from m3d2.errors import InputError

LABELS = {"mlm": "MLM", "mrc": "MRC", "sap": "SAP-PM", "og": "OG"}
VAL_SEED = 7_919  # the validation draws (steps, masks) are fixed: every validation scores the same samples


# -- the samples: a teacher-forced walk of the reference path ------------------------------------------------------
@dataclass
class WalkStep:
    """The episodes of a batch whose sampled step is ``t``: their batch ``rows``, model ``inputs`` (the agent's
    step inputs restricted to them), current map node ``here``, REVERIE object target index (-100: none), maps."""

    t: int
    rows: list[int]
    inputs: dict
    here: list[int]
    obj_target: list[int]
    maps: list[TopoMap]
    obs: NavObservation


def walk_reference(agent: Agent, episodes: list[Episode], steps, autocast=None) -> Iterator[WalkStep]:
    """Walk each episode's reference path up to its step ``steps[b]`` through ``agent``'s environment, maps and
    input assembly (every step observed and encoded, as in a teacher-forcing rollout); yield, for each step t at
    which some episodes stop, their :class:`WalkStep` (the map holds the observations of steps 0..t)."""
    env, B = agent.env, len(episodes)
    obs = env.reset(episodes)
    maps = [TopoMap() for _ in range(B)]
    banks = {"pano": FeatureBank(), "bsg": FeatureBank()}
    prev_bev: list = [None] * B
    prev_pos: list = [None] * B
    for t in range(int(max(steps)) + 1):
        active = [b for b in range(B) if not obs.done[b]]
        for b in active:
            if obs.viewpoints[b] != episodes[b].path[t]:  # an invariant of the walk, not an input error
                raise RuntimeError(f"walk of {episodes[b].instr_id} left its reference path at step {t}")
        s, info = agent._inputs(obs, active, maps, banks, prev_bev, prev_pos, t, autocast)
        due = [i for i, b in enumerate(active) if steps[b] == t]
        if due:
            idx = torch.as_tensor(due, device=agent.device)
            rows = [active[i] for i in due]
            yield WalkStep(
                t=t,
                rows=rows,
                inputs={k: v[idx] if torch.is_tensor(v) else v for k, v in s.items()},
                here=[info["here"][i] for i in due],
                obj_target=[info["obj_target"][i] for i in due],
                maps=[maps[b] for b in rows],
                obs=obs,
            )
        obs = env.step([episodes[b].path[t + 1] if not obs.done[b] and steps[b] > t else None for b in range(B)])


# -- the objective -------------------------------------------------------------------------------------------------
class PretrainObjective(nn.Module):
    """The unweighted loss terms and statistics of one task on one batch (see the module docstring), as a module
    holding the navigator (``nav``) and the heads (``heads``), so DDP can wrap it and checkpoints hold both."""

    def __init__(
        self,
        model: Navigator,
        agent: Agent,
        tokenizer: InstructionTokenizer,
        cfg: PretrainConfig,
        labels=None,
        r4r: bool = False,
    ):
        super().__init__()
        self.nav, self.agent, self.cfg, self.r4r = model, agent, cfg, r4r
        self.heads = PretrainHeads(model, tokenizer.vocab_size)
        self.tok, self.labels = tokenizer, labels  # labels: the object store MRC reads (None: no MRC)
        vocab = {t: i for i, t in enumerate(tokenizer.vocab())}
        self.special_ids = [vocab[t] for t in SPECIAL_TOKENS]
        self.mask_id = vocab[MASK]
        self.word_ids = np.setdiff1d(np.arange(tokenizer.vocab_size), self.special_ids)

    def forward(self, task: str, batch: list[Episode], rng: np.random.Generator, autocast=None):
        """(loss, {"loss": float}, stats): the weighted loss of ``task`` on ``batch``; ``stats`` the sums behind
        the log (``<term>`` sums, ``n_<term>`` their units, ``correct`` / ``total`` for the accuracy)."""
        terms, stats = self.terms(task, batch, rng, autocast)
        loss = weigh(task, terms, self.cfg)
        return loss, {"loss": loss.item()}, stats

    def terms(self, task, batch, rng, autocast=None) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """Named unweighted loss terms (means over their units) and the statistics of ``task`` on ``batch``."""
        dev = self.agent.device
        ids, mask = self.tok.encode([ep.instruction for ep in batch], self.cfg.model.max_text_len)
        labels = None
        if task == "mlm":
            ids, labels = mask_words(
                ids, mask, self.special_ids, self.mask_id, self.word_ids, self.cfg.pretrain.mask_prob, rng
            )
        steps = sample_steps([len(ep.path) for ep in batch], rng, at_goal=task == "og", limit=self.agent.budget)
        sums: dict[str, torch.Tensor] = {}
        stats: dict[str, float] = {"correct": 0.0, "total": 0.0}
        for g in walk_reference(self.agent, batch, steps, autocast):
            s = dict(g.inputs)
            if task == "mrc":
                mrc_mask, mrc_target = self._mask_views(g, s, rng)
            ctx = autocast() if autocast is not None else torch.autocast(dev.type, enabled=False)
            with ctx, EncoderTap(self.nav) as tap:
                text_mask = torch.as_tensor(mask[g.rows], device=dev)
                text = self.nav.encode_text(torch.as_tensor(ids[g.rows], device=dev), text_mask)
                out = self.nav.step(TextMemory(text, text_mask, {}), s)
                if task == "mlm":
                    losses, counts = self._mlm(tap, text, text_mask, torch.as_tensor(labels[g.rows], device=dev))
                elif task == "mrc":
                    losses, counts = self._mrc(tap, s, mrc_mask, mrc_target)
                elif task == "sap":
                    losses, counts = self._sap(tap, out, g, batch)
                else:
                    losses, counts = self._og(out, g)
            zero = 0.0 * out["logits"].float().sum()  # keeps a term in the graph when it has no unit
            for k, v in losses.items():
                sums[k] = sums.get(k, zero) + v
            for k, v in counts.items():
                stats[k] = stats.get(k, 0.0) + float(v)
        terms = {}
        for k, total in sums.items():
            terms[k] = total / max(stats[f"n_{k}"], 1.0)
            stats[k] = float(total.detach())
        return terms, stats

    # -- per task: the loss sums over the units of one walk step, and the counts ------------------------------------
    def _mlm(self, tap, text, text_mask, labels) -> tuple[dict, dict]:
        sel = labels != IGNORE
        words = []
        for branch, readout in self.heads.readout.items():
            tokens, token_mask = branch_tokens(tap, branch)
            words.append(readout(text, tokens, token_mask))
        h = self.heads.mlm_transform(torch.stack(words).mean(0)[sel])  # (n, D) the masked words, branches averaged
        logits = (h @ self.nav.text.tok.weight.t() + self.heads.mlm_bias).float()  # (n, vocab)
        target = labels[sel]
        n = int(sel.sum())
        return (
            {"mlm": F.cross_entropy(logits, target, reduction="sum")},
            {"n_mlm": n, "correct": int((logits.argmax(-1) == target).sum()), "total": n},
        )

    def _mask_views(self, g: WalkStep, s: dict, rng) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero the features of the masked views of each sample in ``s`` (its views, hence the candidate tokens
        gathered from them; object tokens are removed); (R, V) masked views and (R, V, C) their targets."""
        nav, pano, dev = self.nav, self.agent.stores.pano, self.agent.device
        for k in ("obj_feats", "obj_angles", "obj_mask"):
            s.pop(k, None)
        views = s["views"]
        R, V = views.shape[:2]
        masked = np.zeros((R, V), dtype=bool)
        target = np.zeros((R, V, NUM_CLASSES), dtype=np.float32)
        angle_feats = np.zeros((R, V, 4), dtype=np.float32)
        feat_dim = 0
        for i, b in enumerate(g.rows):
            key = (g.obs.scans[b], g.obs.viewpoints[b])
            angles = np.asarray(pano.angles(*key))
            feat_dim = np.asarray(pano.get(*key)).shape[1]
            _, obj_angles, classes = self.labels.objects(*key)
            dist, labelled = view_labels(angles, obj_angles, classes)
            v = len(angles)
            pick = labelled & (rng.random(v) < self.cfg.pretrain.view_mask_prob)
            if labelled.any() and not pick.any():  # at least one masked view where a view has a label
                pick[rng.choice(np.flatnonzero(labelled))] = True
            masked[i, :v], target[i, :v] = pick, dist
            angle_feats[i, :v] = self.agent._view_directions(g.obs, b, len(g.obs.cand_viewpoints[b]))[0]
        m = torch.as_tensor(masked, device=dev)
        zero = nav.encode_views(torch.zeros(R, V, feat_dim, device=dev), torch.as_tensor(angle_feats, device=dev))
        s["views"] = torch.where(m[..., None], zero.to(views.dtype), views)
        return m, torch.as_tensor(target, device=dev)

    def _mrc(self, tap, s, masked, target) -> tuple[dict, dict]:
        x, _ = tap.out["local"]  # (R, 1 + K + V, D): stop, candidates, views
        k, v = s["cand_mask"].shape[1], s["views"].shape[1]
        logp = F.log_softmax(self.heads.mrc(x[:, 1 + k : 1 + k + v][masked]).float(), -1)  # (n, C)
        t = target[masked]
        n = int(masked.sum())
        return (
            {"mrc": F.kl_div(logp, t, reduction="sum")},  # sum over views and classes of t (log t - log p)
            {"n_mrc": n, "correct": int((logp.argmax(-1) == t.argmax(-1)).sum()), "total": n},
        )

    def sap_targets(self, g: WalkStep, batch) -> tuple[list[int], list[float]]:
        """Per sample of ``g``: the map-space action target (0 = stop) and the progress target y."""
        targets, progress = [], []
        for b, tmap, here in zip(g.rows, g.maps, g.here):
            ep = batch[b]
            graph = self.agent.env.world.graph(ep.scan)
            targets.append(demonstrator_target(ep, graph, tmap, here, self.r4r, self.cfg.policy.path_teacher))
            idx = graph.index
            progress.append(progress_target(graph.dist, idx[g.obs.viewpoints[b]], idx[ep.start], idx[ep.goal]))
        return targets, progress

    def _sap(self, tap, out, g: WalkStep, batch) -> tuple[dict, dict]:
        dev = self.agent.device
        targets, progress = self.sap_targets(g, batch)
        tgt = torch.as_tensor(targets, device=dev)
        y = torch.as_tensor(progress, device=dev, dtype=torch.float32)
        stops = ("graph", "grid") if self.nav.use_bsg else ("pano_global", "local")
        p = torch.sigmoid(self.heads.pm(torch.cat([tap.out[n][0][:, 0] for n in stops], -1)).float().squeeze(-1))
        n = len(targets)
        losses = {"pm": ((y - p) ** 2).sum()}
        counts = {"n_pm": n, "correct": int((out["logits"].argmax(-1) == tgt).sum()), "total": n}
        for branch in ("pano", "bsg"):
            if branch in out:
                losses[f"sap_{branch}"] = F.cross_entropy(out[branch].float(), tgt, reduction="sum")
                counts[f"n_sap_{branch}"] = n
        return losses, counts

    def _og(self, out, g: WalkStep) -> tuple[dict, dict]:
        if "objects" not in out:
            raise InputError("pretrain task og needs object inputs (REVERIE with --objects)")
        tgt = torch.as_tensor(g.obj_target, device=self.agent.device)
        ok = tgt >= 0
        scores = out["objects"].float()[ok]
        n = int(ok.sum())
        return (
            {"og": F.cross_entropy(scores, tgt[ok], reduction="sum")},
            {"n_og": n, "correct": int((scores.argmax(-1) == tgt[ok]).sum()), "total": n},
        )


def weigh(task: str, terms: dict[str, torch.Tensor], cfg: PretrainConfig) -> torch.Tensor:
    """The loss of ``task`` from its named terms: the one place the weights apply (see the module docstring)."""
    if task != "sap":
        return terms[task]
    o = cfg.pretrain
    pano = terms.get("sap_pano")
    bsg = terms["sap_bsg"] + o.pm_weight * terms["pm"] if "sap_bsg" in terms else None  # L_SAP-PM
    if bsg is None:  # panoramic branch only: it monitors the progress
        return pano + o.pm_weight * terms["pm"]
    if pano is None:
        return bsg
    return o.sap_balance * pano + (1 - o.sap_balance) * bsg


# -- the trainer's task ----------------------------------------------------------------------------------------------
def resolve_tasks(cfg: PretrainConfig, dataset: str, has_objects: bool, use_pano: bool, echo=print) -> list[str]:
    """The run's tasks: ``pretrain.tasks``, or mlm, mrc, sap (+ og on REVERIE) less what the inputs cannot give."""
    object_goal = get_spec(dataset).object_goal
    needs = {
        "mrc": (has_objects and use_pano, "an object store (--objects) and the panoramic branch"),
        "og": (has_objects and object_goal, "REVERIE and an object store (--objects)"),
    }
    if cfg.pretrain.tasks:
        for t in cfg.pretrain.tasks:
            if t in needs and not needs[t][0]:
                raise InputError(f"pretrain task {t} needs {needs[t][1]}")
        return list(cfg.pretrain.tasks)
    tasks = ["mlm", "mrc", "sap"] + (["og"] if object_goal else [])
    for t in [t for t in tasks if t in needs and not needs[t][0]]:
        echo(f"pretrain: no {t.upper()} (it needs {needs[t][1]})")
        tasks.remove(t)
    return tasks


class PretrainTask(NavTask):
    """One pretraining step (one task on one batch) and the tasks' validation; reuses :class:`NavTask`'s resumable
    episode batches. ``net`` is the :class:`PretrainObjective` or its DDP wrapper."""

    def __init__(
        self,
        cfg: PretrainConfig,
        dataset,
        objective: PretrainObjective,
        tasks,
        ratios,
        episodes,
        val_episodes,
        sampler,
        world,
        net,
        info,
        echo=print,
    ):
        super().__init__(cfg, dataset, objective.agent, None, episodes, val_episodes, sampler, world, net)
        self.objective, self.tasks, self.info, self.echo = objective, list(tasks), info, echo
        r = np.asarray(ratios if ratios else [1.0] * len(tasks), dtype=np.float64)
        self.p = r / r.sum()
        self.accum: dict[str, dict[str, float]] = {}  # per task since the last log line (stored in checkpoints)
        self.done = 0

    def task_of(self, step: int) -> str:
        """The task of optimiser step ``step``: a function of the seed and the step (same on every process)."""
        return self.tasks[int(np.random.default_rng([self.cfg.train.seed, step]).choice(len(self.tasks), p=self.p))]

    def train_step(self, step: int, autocast):
        task = self.task_of(step)
        rng = np.random.default_rng([self.cfg.train.seed, step, self.info.rank, 1])
        loss, values, stats = self.net(task, self._batch(step), rng, autocast)
        acc = self.accum.setdefault(task, {})
        for k, v in {**stats, "batches": 1.0, "weighted": values["loss"]}.items():
            acc[k] = acc.get(k, 0.0) + v
        self.done = step + 1
        return loss, values

    def log_fields(self) -> dict:
        """Per task: its weighted loss and terms (means over its batches), accuracy, batches since the last line."""
        fields = {"epoch": self.epoch}
        flat = {f"{t}|{k}": v for t in self.tasks for k, v in self.accum.get(t, {}).items()}
        flat = mean_over_ranks(flat, self.info)  # every process ran the same tasks: same keys
        self.accum.clear()
        for t in self.tasks:
            a = {k.split("|", 1)[1]: v for k, v in flat.items() if k.startswith(f"{t}|")}
            if not a:
                continue
            n = a["batches"]
            fields[f"loss_{t}"] = a["weighted"] / n
            fields[f"batches_{t}"] = n
            if a["total"] > 0:
                fields[f"acc_{t}"] = a["correct"] / a["total"]
            terms = [k for k in a if f"n_{k}" in a]
            if len(terms) > 1:
                for k in terms:
                    fields[f"loss_{k}"] = a[k] / max(a[f"n_{k}"], 1.0)
            if self.info.is_main:
                acc = f"  acc {100 * fields[f'acc_{t}']:.1f} %" if f"acc_{t}" in fields else ""
                more = "".join(f"  {k} {fields[f'loss_{k}']:.4f}" for k in terms if len(terms) > 1)
                self.echo(f"step {self.done} {LABELS[t]}: loss {fields[f'loss_{t}']:.4f}{more}{acc} ({int(n)} batches)")
        return fields

    def validate(self, step: int) -> Validation | None:
        if not self.val_episodes:
            return None
        obj, bs = self.objective, self.cfg.train.batch_size
        was = obj.training
        obj.eval()
        record = {}
        with torch.no_grad():
            for ti, task in enumerate(self.tasks):
                total = {"weighted": 0.0, "batches": 0.0, "correct": 0.0, "total": 0.0}
                for j in range(0, len(self.val_episodes), bs):
                    rng = np.random.default_rng([VAL_SEED, ti, j])
                    terms, stats = obj.terms(task, self.val_episodes[j : j + bs], rng)
                    total["weighted"] += float(weigh(task, terms, self.cfg))
                    total["batches"] += 1
                    total["correct"] += stats["correct"]
                    total["total"] += stats["total"]
                record[f"val/loss_{task}"] = total["weighted"] / total["batches"]
                if total["total"]:
                    record[f"val/acc_{task}"] = total["correct"] / total["total"]
        obj.train(was)
        record["val/loss"] = float(np.mean([record[f"val/loss_{t}"] for t in self.tasks]))
        key = "val/acc_sap" if "sap" in self.tasks else f"val/acc_{self.tasks[0]}"
        if self.cfg.train.select_metric != "auto":
            key = f"val/{self.cfg.train.select_metric}"
        return Validation(record, key, higher_is_better=not key.endswith("loss") and "loss_" not in key)

    def format_validation(self, record: dict[str, float]) -> str:
        parts = []
        for t in self.tasks:
            if f"val/acc_{t}" in record:
                parts.append(f"{LABELS[t]} acc {100 * record[f'val/acc_{t}']:.2f} %")
            if f"val/loss_{t}" in record:
                parts.append(f"{LABELS[t]} loss {record[f'val/loss_{t}']:.4f}")
        return "  ".join(parts) or "  ".join(f"{k} {v:.4f}" for k, v in record.items())


# -- the run -----------------------------------------------------------------------------------------------------------
def build_objective(
    cfg: PretrainConfig, world: NavWorld, dataset: str, stores: Stores, tokenizer: InstructionTokenizer, device
) -> PretrainObjective:
    """The navigator (as ``train-nav`` builds it), its agent and the heads. ``stores.objects`` gives the model
    object tokens on REVERIE only; on R2R / R4R it is read for MRC's labels alone (so that ``train-nav --init``
    without ``--objects`` builds the same network)."""
    nav_cfg = cfg.navigator()
    model_stores = Stores(
        bev=stores.bev, pano=stores.pano, objects=stores.objects if get_spec(dataset).object_goal else None
    )
    model = build_navigator(nav_cfg, tokenizer.vocab_size, store_dims(model_stores)).to(device)
    agent = build_agent(model, nav_cfg, world, dataset, tokenizer, model_stores, device)
    return PretrainObjective(model, agent, tokenizer, cfg, stores.objects, get_spec(dataset).follows_path).to(device)


def pretrain(
    cfg: PretrainConfig,
    data: str | os.PathLike,
    dataset: str,
    stores: Stores,
    out_dir,
    *,
    resume: bool = False,
    stop_after: int | None = None,
    progress: bool = True,
    echo=print,
    store_paths: dict | None = None,
) -> dict:
    """Pretrain a navigator on ``dataset`` of the world ``data`` into ``out_dir``; returns the trainer's summary.

    ``stores.objects`` feeds the model's object tokens on REVERIE only; on R2R / R4R it is read for MRC's labels."""
    threads = torch.get_num_threads()
    if cfg.train.threads:
        torch.set_num_threads(cfg.train.threads)
    try:
        with removed_on_failure(out_dir):  # no stub run folder left by a run that fails before its checkpoint
            return _pretrain(cfg, data, dataset, stores, out_dir, resume=resume, stop_after=stop_after,
                             progress=progress, echo=echo, store_paths=store_paths)
    finally:
        torch.set_num_threads(threads)


def _pretrain(cfg, data, dataset, stores, out_dir, *, resume, stop_after, progress, echo, store_paths) -> dict:
    device = resolve_device(cfg.train.device, "train.device")
    info = init_distributed(device)
    out = Path(out_dir)
    if not resume and (out / "last.pt").exists():
        raise InputError(f"--out {out}: already holds a run (last.pt); pass --resume or choose another folder")
    nav_cfg = cfg.navigator()
    check_stores(nav_cfg, dataset, stores)
    if resume and (out / "last.pt").is_file():  # (R2R / R4R record no object store: only its labels are read)
        match_checkpoint(stores, load_checkpoint(out / "last.pt", kind="pretrain"), f"--resume {out}", out / "last.pt")
    amp, amp_reason = run_amp(cfg.train.amp, device, out / "last.pt" if resume else None, kind="pretrain")
    cfg = replace(cfg, train=replace(cfg.train, amp=amp))
    nav_cfg = cfg.navigator()
    t = cfg.train
    world = NavWorld(data)
    episodes, val_episodes = run_episodes(world, dataset, nav_cfg, info.world)
    tokenizer = make_tokenizer(nav_cfg, episodes)
    if info.is_main:
        warn_long_instructions(tokenizer, nav_cfg, {"train": episodes, "validation": val_episodes}, echo)
    tasks = resolve_tasks(
        cfg, dataset, stores.objects is not None, cfg.policy.branch != "bsg", echo if info.is_main else (lambda s: None)
    )
    ratios = list(cfg.pretrain.ratios)

    seed_all(t.seed)
    objective = build_objective(cfg, world, dataset, stores, tokenizer, device)
    dims = store_dims(objective.agent.stores)
    o = cfg.optim
    optimizer, scheduler = adam_with_schedule(objective.parameters(), o, t.max_steps)
    torch.manual_seed(t.seed + info.rank)
    revision = git_revision()
    net = objective
    if info.world > 1:  # every process starts from the same weights (DDP broadcasts rank 0's)
        net = DistributedDataParallel(objective, find_unused_parameters=True)  # a task leaves heads unused
    sampler = ResumableSampler(len(episodes), t.seed, info.rank, info.world)
    task = PretrainTask(cfg, dataset, objective, tasks, ratios, episodes, val_episodes, sampler, world, net, info, echo)
    extra = {
        "dataset": dataset,
        "vocab": tokenizer.vocab(),
        "dims": dims,
        "stores": store_signature(objective.agent.stores),
        "tasks": tasks,
        "pretrain_log": task.accum,
    }  # the dict itself: every checkpoint stores the per-task log accumulator
    trainer = Trainer(
        kind="pretrain",
        model=objective,
        net=net,
        optimizer=optimizer,
        scheduler=scheduler,
        task=task,
        schedule=Schedule.of(t),
        out=out,
        info=info,
        config=to_dict(cfg),
        revision=revision,
        grad_clip=o.grad_clip,
        amp=amp,
        device=device,
        desc="pretrain",
        progress=progress,
        echo=echo,
        extra=extra,
        schema=NAVIGATOR,
    )
    if resume:
        trainer.resume(out / "last.pt")
        task.accum.update(load_checkpoint(out / "last.pt", kind="pretrain").get("pretrain_log", {}))
    if info.is_main:
        _write_run_record(out, cfg, dataset, objective, tokenizer, tasks, ratios, (amp, amp_reason), revision, info,
                          device, (len(episodes), len(val_episodes)), store_paths, echo)
    summary = trainer.fit(stop_after)
    shutdown(info)
    return summary


def _write_run_record(out: Path, cfg: PretrainConfig, dataset: str, objective: PretrainObjective, tokenizer,
                      tasks: list[str], ratios: list[float], precision: tuple[bool, str], revision: str, info, device,
                      sizes: tuple[int, int], store_paths: dict | None, echo) -> None:
    """The main process's record of a run that starts or resumes: ``config.yaml``, the vocabulary, ``run.json``
    and the two lines that say what runs."""
    (amp, amp_reason), (n_train, n_val) = precision, sizes
    n_nav = sum(p.numel() for p in objective.nav.parameters())
    n_heads = sum(p.numel() for p in objective.heads.parameters())
    write_run_files(out, cfg, tokenizer, revision=revision, info=info, device=device, dataset=dataset,
                    precision=precision, sizes=sizes, store_paths=store_paths, tasks=tasks,
                    ratios=ratios or [1.0] * len(tasks), parameters=n_nav, head_parameters=n_heads)
    echo(
        f"git {revision}  world {info.world}  device {device}  {dataset}: train {n_train}  val "
        f"{n_val} instructions  tasks {' '.join(LABELS[x] for x in tasks)}  parameters "
        f"{n_nav:,} + heads {n_heads:,}"
    )
    echo(f"precision: {'bfloat16 autocast' if amp else 'float32'} ({amp_reason}); config: {out / 'config.yaml'}")
