"""The pretraining configuration (``bsg pretrain``): frozen dataclasses loaded from YAML by :mod:`bsg.runtime.config`.

The navigator's own sections (``model``, ``policy``) are those of :class:`~bsg.navigator.config.NavConfig`, so a
pretraining run builds exactly the network ``bsg train-nav`` finetunes (``train-nav --init`` needs the same
``model`` and ``policy`` values). Every default is the paper's pretraining value (supplementary "Pretraining
Objectives", "Training Details"; sec. 3.3 "Pretraining"): MLM / MRC / SAP-PM (/ OG on REVERIE) with equal sampling
ratios, one task per mini-batch, 15 % of the word tokens masked, weight 0.5 between L_SAP (panoramic branch) and
L_SAP-PM (BSG branch), Adam lr 1e-4, batch 32, 100k iterations.
"""

from __future__ import annotations

import os
import typing
from dataclasses import dataclass, field

from bsg.navigator.config import DataConfig, ModelConfig, NavConfig, OptimConfig, PolicyConfig, TrainConfig
from bsg.runtime import config as runtime_config
from bsg.runtime.config import check

TASKS = ("mlm", "mrc", "sap", "og")


@dataclass(frozen=True)
class ObjectivesConfig:
    """The pretraining tasks, their sampling ratios and the knobs of their losses."""

    tasks: tuple[str, ...] = ()  # empty: mlm, mrc, sap (+ og for REVERIE); mrc needs an object store (--objects)
    ratios: tuple[float, ...] = ()  # sampling ratio of each task (empty: equal, the paper's MLM:MRC:SAP-PM:OG 1:1:1:1)
    mask_prob: float = 0.15  # MLM: probability of a word token to be predicted (BERT's 80/10/10 replacement)
    view_mask_prob: float = 0.15  # MRC: probability of a labelled panoramic view to be masked (DUET's rate)
    sap_balance: float = 0.5  # L_SAP-task = w L_SAP(panoramic) + (1 - w) L_SAP-PM(BSG) (paper: 0.5)
    pm_weight: float = 1.0  # weight of the progress term (y - p)^2 inside L_SAP-PM (paper's equation: 1)

    def __post_init__(self):
        for t in self.tasks:
            check(t in TASKS, "pretrain.tasks", f"a list of {', '.join(TASKS)}")
        check(len(set(self.tasks)) == len(self.tasks), "pretrain.tasks", "no task twice")
        check(
            not self.ratios or len(self.ratios) == len(self.tasks),
            "pretrain.ratios",
            "empty or one ratio per task of pretrain.tasks",
        )
        check(all(r > 0 for r in self.ratios), "pretrain.ratios", "positive numbers")
        check(0.0 < self.mask_prob < 1.0, "pretrain.mask_prob", "in (0, 1)")
        check(0.0 < self.view_mask_prob < 1.0, "pretrain.view_mask_prob", "in (0, 1)")
        check(0.0 <= self.sap_balance <= 1.0, "pretrain.sap_balance", "in [0, 1]")
        check(self.pm_weight >= 0.0, "pretrain.pm_weight", ">= 0")


@dataclass(frozen=True)
class PretrainConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    pretrain: ObjectivesConfig = field(default_factory=ObjectivesConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=lambda: OptimConfig(lr=1e-4))  # paper: Adam 1e-4 for pretraining
    train: TrainConfig = field(default_factory=lambda: TrainConfig(max_steps=100_000, batch_size=32))

    def navigator(self) -> NavConfig:
        """The :class:`NavConfig` the navigator and the agent are built from (its loss section is unused here)."""
        return NavConfig(model=self.model, policy=self.policy, data=self.data, optim=self.optim, train=self.train)


def from_dict(data: dict, source: str = "<dict>") -> PretrainConfig:
    return runtime_config.from_dict(PretrainConfig, data, source)


def load_config(path: str | os.PathLike | None = None, overrides: typing.Sequence[str] = ()) -> PretrainConfig:
    """Read a YAML pretraining config (defaults when ``path`` is None) and apply ``section.key=value`` overrides."""
    return runtime_config.load_config(PretrainConfig, path, overrides)
