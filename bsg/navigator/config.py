"""The navigator's configuration: frozen dataclasses loaded from YAML by :mod:`bsg.runtime.config`.

Every number of the paper (sec. 3.1-3.2, Implementation Details, supplementary Training Details) is a field whose
default is the paper's value; a CPU config (``nav_demo.yaml``) states each deviation and its reason beside it.
The switches of the paper's ablations (branch, |Omega^n|, pooling, BEV update, decision space, fusion weights) are
fields of :class:`PolicyConfig`.
"""

from __future__ import annotations

import os
import typing
from dataclasses import dataclass, field

from bsg.runtime import config as runtime_config
from bsg.runtime.config import apply_overrides, check, to_dict, to_yaml  # noqa: F401 (the navigator's config API)


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of the encoders (paper: LXMERT-sized, 9 text layers, 2 panoramic and 4 BSG cross-modal layers)."""

    hidden: int = 768
    num_heads: int = 12
    ffn_dim: int = 3072
    dropout: float = 0.1
    text_layers: int = 9
    pano_layers: int = 2  # cross-modal layers of the panoramic branch (local and global encoders)
    bsg_layers: int = 4  # cross-modal layers of each BSG encoder (graph level, grid level)
    max_text_len: int = 80
    vocab_size: int = 4000  # of the WordPiece vocabulary trained on the training instructions (no vocab file)
    vocab_file: str = ""  # a vocab.txt (e.g. bert-base-uncased's) instead of training one
    angle_dim: int = 4  # sin/cos heading, sin/cos elevation
    object_classes: bool = False  # REVERIE: add a learned embedding of each candidate object's annotated class
    #   (the object store's class_ids, the 17 classes) to its token. Not in the paper, whose ImageNet ViT features of
    #   the annotated boxes already carry the category; a from-scratch CNN's pooled features do not (OG at chance)
    pos_init_std: float = 0.02  # std of the text encoder's position embeddings at initialisation, that of the word
    #   embeddings (BERT / LXMERT initialise both at 0.02). 1.0, PyTorch's nn.Embedding default and the behaviour
    #   before this field, makes the positions outweigh the words 50 to 1 after the embedding LayerNorm: the
    #   navigator then learns to ignore the instruction (README, "Does the navigator read the instruction?"); the
    #   tables recorded before it were trained so and are found again with --set model.pos_init_std=1.0

    def __post_init__(self):
        check(self.hidden % self.num_heads == 0, "model.hidden", "a multiple of model.num_heads")
        for name in ("hidden", "num_heads", "ffn_dim", "pano_layers", "bsg_layers", "max_text_len"):
            check(getattr(self, name) >= 1, f"model.{name}", ">= 1")
        check(self.text_layers >= 0, "model.text_layers", ">= 0")
        check(0.0 <= self.dropout < 1.0, "model.dropout", "in [0, 1)")
        check(self.pos_init_std > 0.0, "model.pos_init_std", "> 0")


@dataclass(frozen=True)
class PolicyConfig:
    """The BSG decision rule and the ablation switches (paper sec. 3.1-3.2)."""

    branch: str = "full"  # full (BSG + panoramic) | pano (the DUET basic agent) | bsg (BSG branch only)
    node_cells: int = 9  # |Omega^n|: BEV cells averaged into a node embedding and pooled into a candidate score
    pooling: str = "gaussian"  # gaussian (truncated, normalised bivariate Gaussian) | uniform
    gaussian_var: float = 2.0  # diagonal of the covariance (paper: diag(2), mean 0)
    gaussian_unit: str = "m"  # m: offsets in metres (Eq. 8 uses coordinates) | cell: in grid cells
    bev_update: bool = True  # temporal BEV update: B_{t+1} attends to B_t over the overlap Omega^o (Eq. 2)
    decision: str = "both"  # both (graph + grid, Eq. 10) | graph (s^g only) | grid (s_hat^c only)
    fuse_weight: float = 0.5  # W_f of Eq. 10: s = W_f s_hat^c + (1 - W_f) s^g
    bsg_weight: float = 0.7  # the two branches: 0.7 BSG / 0.3 panoramic (paper); the released script uses 0.5
    fusion: str = "fixed"  # fixed: the constants fuse_weight and bsg_weight (paper) | learned: each weight is
    #   sigmoid(Linear([stop tokens of the two fused encoders])) per episode step, as DUET fuses its local and global
    #   scores, initialised to the constants (zero weights, bias logit(constant)); not in the paper
    max_actions: int = 15  # DUET's budget; R4R episodes get twice as many (longer paths)
    path_teacher: str = "nearest"  # R4R's demonstrator (which reference node it heads for): nearest: after the
    #   last visit of the node it stands on, else the reference node nearest to it (every run recorded before the
    #   field); ordered: the first reference node, in path order, not visited yet, and stop once every one is
    return_to_best: bool = True  # at the step limit, go back to the visited node with the highest stop score
    progress_feature: bool = False  # add the action count t / limit to every stop token (not in the paper)
    stop_at_current: bool = False  # the graph encoders' stop token sits at the current node in the graph-distance
    #   bias (its row holds the current node's distances; DUET and the paper leave it 0 to every node, so the stop
    #   token cannot tell which map node is "here" except by the position features)

    def __post_init__(self):
        check(self.branch in ("full", "pano", "bsg"), "policy.branch", "full, pano or bsg")
        check(self.node_cells in (4, 9, 16), "policy.node_cells", "4, 9 or 16")
        check(self.pooling in ("gaussian", "uniform"), "policy.pooling", "gaussian or uniform")
        check(self.gaussian_unit in ("m", "cell"), "policy.gaussian_unit", "m or cell")
        check(self.gaussian_var > 0, "policy.gaussian_var", "> 0")
        check(self.decision in ("both", "graph", "grid"), "policy.decision", "both, graph or grid")
        check(0.0 <= self.fuse_weight <= 1.0, "policy.fuse_weight", "in [0, 1]")
        check(0.0 <= self.bsg_weight <= 1.0, "policy.bsg_weight", "in [0, 1]")
        check(self.fusion in ("fixed", "learned"), "policy.fusion", "fixed or learned")
        if self.fusion == "learned":  # the weights start at the constants: logit(0) and logit(1) are infinite
            check(0.0 < self.fuse_weight < 1.0, "policy.fuse_weight", "in (0, 1) with policy.fusion=learned")
            check(0.0 < self.bsg_weight < 1.0, "policy.bsg_weight", "in (0, 1) with policy.fusion=learned")
        check(self.max_actions >= 1, "policy.max_actions", ">= 1")
        check(self.path_teacher in ("nearest", "ordered"), "policy.path_teacher", "nearest or ordered")


@dataclass(frozen=True)
class LossConfig:
    """Finetuning objectives (supplementary, Eq. 15-16): L = alpha * L_TF + L_SF (+ og_weight * L_OG)."""

    tf_weight: float = 0.2  # alpha
    sf_weight: float = 1.0
    og_weight: float = 1.0  # REVERIE object grounding
    branch_weight: float = 0.5  # each branch's own fused scores are also supervised (0: only the combined score)


@dataclass(frozen=True)
class DataConfig:
    """Which instructions train and validate; augmentation files (``<PREFIX>_train_aug.json``) join the train split."""

    train_split: str = "train"
    val_split: str = "val_unseen"
    use_aug: bool = True  # add tasks/<PREFIX>_train_aug.json when present (speaker-style extra instructions)
    val_episodes: int = 0  # validate on the first N episodes of the split (0: all)


@dataclass(frozen=True)
class OptimConfig:
    """Adam (paper: lr 1e-5 for finetuning after pretraining), warm-up then constant or cosine."""

    lr: float = 1e-5
    weight_decay: float = 0.0
    warmup_steps: int = 0
    min_lr_ratio: float = 1.0  # 1: constant after warm-up (DUET); < 1: cosine down to lr * min_lr_ratio
    grad_clip: float = 40.0

    def __post_init__(self):
        check(self.lr > 0, "optim.lr", "> 0")
        check(0 < self.min_lr_ratio <= 1.0, "optim.min_lr_ratio", "in (0, 1]")


@dataclass(frozen=True)
class TrainConfig(runtime_config.TrainConfig):
    """The run's length (paper: batch 8 for 25k iterations), periods, seed, device, precision, budget
    (:class:`bsg.runtime.config.TrainConfig`), torch's thread count and the metric that selects ``best.pt``."""

    max_steps: int = 25_000
    threads: int = 0  # torch intra-op threads (0: torch's default, one per core)
    select_metric: str = "auto"  # auto: SR + SPL (R2R, R4R) or SPL (REVERIE), as the paper selects

    def __post_init__(self):
        super().__post_init__()
        check(self.threads >= 0, "train.threads", ">= 0 (0: torch's default)")


@dataclass(frozen=True)
class NavConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


def from_dict(data: dict, source: str = "<dict>") -> NavConfig:
    return runtime_config.from_dict(NavConfig, data, source)


def load_config(path: str | os.PathLike | None = None, overrides: typing.Sequence[str] = ()) -> NavConfig:
    """Read a YAML navigator config (defaults when ``path`` is None) and apply ``section.key=value`` overrides."""
    return runtime_config.load_config(NavConfig, path, overrides)
