"""The detector's configuration: frozen dataclasses loaded from YAML, with type-checked ``--set`` overrides.

Every number of the paper (sec. 3.1, 3.3, Implementation Details, supplementary Training Details) is a field
whose default is the paper's value. A YAML file holds up to five sections (``model``, ``loss``, ``data``,
``optim``, ``train``); a key that is not a field is an error, and so is a value of the wrong type.
Only the ``build_*`` factories read these objects; everything else takes explicit arguments. Loading, overrides
and serialisation are :mod:`bsg.runtime.config`'s, shared with the navigator.
"""

from __future__ import annotations

import os
import typing
from dataclasses import dataclass, field

from bsg.runtime import config as runtime_config
from bsg.runtime.config import CONFIG_DIR, apply_overrides, resolve_config_path, to_dict, to_yaml  # noqa: F401
from bsg.runtime.config import check as _check
from bsg.runtime.migrations import DETECTOR


@dataclass(frozen=True)
class ModelConfig:
    """Backbone, BEV encoder (voxel sampling, or LSS depth lift-splat) and DETR-style head. Lengths in metres,
    ego frame."""

    backbone: str = "cnn"  # cnn (from scratch) | timm (by name) | precomputed (features given as input)
    cnn_channels: tuple[int, ...] = (32, 64, 128, 256)  # one stride-2 stage per entry
    timm_name: str = "vit_base_patch16_224"
    timm_pretrained: bool = False
    feature_channels: int = 768  # channels of precomputed features (ViT-B/16 tokens in the official code)
    embed_dim: int = 256
    num_heads: int = 8
    ffn_dim: int = 512
    dropout: float = 0.1
    bev_h: int = 11  # cells along y
    bev_w: int = 11  # cells along x
    x_range: tuple[float, float] = (-5.0, 5.0)
    y_range: tuple[float, float] = (-5.0, 5.0)
    num_z: int = 4  # height anchors per BEV query
    z_range: tuple[float, float] = (-1.0, 2.0)
    num_offsets: int = 2  # learned sampling points per height anchor (deformable attention)
    depth_eps: float = 1e-5  # a reference point with camera depth <= eps is masked
    view_transformer: str = "bevformer"  # bevformer (voxel sampling: the paper's model) | lss (depth lift-splat,
    #   bsg.det.lss; frustum points outside z_range are dropped, num_z / num_offsets / encoder_layers unused)
    #   | bevdepth (lss with a camera-aware depth net and depth supervision, bsg.det.bevdepth: loss.depth_weight)
    depth_range: tuple[float, float] = (1.0, 10.0)  # lss, bevdepth: camera depths (z, metres) covered by the bins
    depth_step: float = 0.5  # lss, bevdepth: bin width, metres ((10 - 1) / 0.5 = 18 bins, centres 1.25 ... 9.75 m)
    encoder_layers: int = 6
    decoder_layers: int = 6
    num_queries: int = 100  # query_init random; grid places bev_h * bev_w * len(grid_query_z) queries instead
    query_init: str = "random"  # random (DETR3D: learned, uniform at start) | grid (one query per cell and height)
    grid_query_z: tuple[float, ...] = (-1.0, 0.0)  # heights (ego z, metres) of the grid queries of a cell
    query_content: str = "embed"  # embed (learned per query) | bev (grid only: the cell's BEV feature + embed)
    decoder_attention: str = "deformable"  # deformable (BEVFormer's decoder, the paper's: decoder_points bilinear
    #   samples of the BEV around each query's reference point, bsg.det.head) | global (multi-head attention over
    #   every BEV cell: every detector recorded before 2026-12-24, and what a checkpoint without the field holds)
    decoder_points: int = 4  # deformable and decoder_image_attention: samples per head (BEVFormer's 4)
    decoder_image_attention: bool = False  # each decoder layer also samples the camera features around the
    #   projections of its reference point (DETR3D's decoder; not in the paper; bsg.det.head)
    num_classes: int = 17
    box_z_range: tuple[float, float] = (-2.0, 2.5)  # range of predicted box centre heights
    box_mode: str = "obb"  # obb (oriented targets) | aabb (axis-aligned targets, yaw 0: the official release)
    yaw_code: str = "sincos"  # sincos (sin yaw, cos yaw: the paper) | sincos2 (sin 2yaw, cos 2yaw: no jump at +-pi/2)
    #   | sincos4 (sin 4yaw, cos 4yaw of the box turned to yaw in [-pi/4, pi/4): bsg.det.boxes)
    topk: int = 50  # detections kept per viewpoint by post-processing
    perspective_aux: bool = False  # image-view head: dense class / depth targets in training (bsg.det.perspective)
    bev_aux: bool = False  # BEV-cell head: dense centre-cell class / offset targets in training (bsg.det.bev_aux)
    dense_depth_aux: bool = False  # bevformer only: image-view depth-bin head (depth_range / depth_step bins)
    #   supervised by the depth images in training (bsg.det.perspective.DepthAuxHead, loss.depth_weight; the train
    #   split reads depth, 'm3d2 build --with-depth'); lss and bevdepth lift with a depth distribution of their own

    def __post_init__(self):
        _check(self.backbone in ("cnn", "timm", "precomputed"), "model.backbone", "cnn, timm or precomputed")
        _check(
            self.view_transformer in ("bevformer", "lss", "bevdepth"),
            "model.view_transformer",
            "bevformer, lss or bevdepth",
        )
        _check(
            not self.dense_depth_aux or self.view_transformer == "bevformer",
            "model.dense_depth_aux",
            "false unless model.view_transformer=bevformer (lss and bevdepth lift with a depth distribution of "
            "their own: bevdepth supervises it)",
        )
        _check(0 < self.depth_range[0] < self.depth_range[1], "model.depth_range", "[low, high] with 0 < low < high")
        bins = (self.depth_range[1] - self.depth_range[0]) / self.depth_step if self.depth_step > 0 else 0.0
        _check(
            round(bins) >= 1 and abs(bins - round(bins)) < 1e-6,
            "model.depth_step",
            "> 0 and dividing model.depth_range into a whole number of bins",
        )
        _check(self.box_mode in ("obb", "aabb"), "model.box_mode", "obb or aabb")
        _check(self.yaw_code in ("sincos", "sincos2", "sincos4"), "model.yaw_code", "sincos, sincos2 or sincos4")
        _check(self.decoder_attention in ("global", "deformable"), "model.decoder_attention", "global or deformable")
        _check(self.decoder_points >= 1, "model.decoder_points", ">= 1")
        _check(self.query_init in ("random", "grid"), "model.query_init", "random or grid")
        _check(self.query_content in ("embed", "bev"), "model.query_content", "embed or bev")
        _check(self.query_content == "embed" or self.query_init == "grid", "model.query_content", "embed unless grid")
        _check(len(self.grid_query_z) >= 1, "model.grid_query_z", "at least one height")
        _check(self.embed_dim % self.num_heads == 0, "model.embed_dim", "a multiple of model.num_heads")
        _check(self.embed_dim % 2 == 0, "model.embed_dim", "an even number")
        for name in ("bev_h", "bev_w", "num_z", "num_offsets", "encoder_layers", "decoder_layers", "num_queries"):
            _check(getattr(self, name) >= 1, f"model.{name}", ">= 1")
        for name in ("x_range", "y_range", "z_range", "box_z_range"):
            lo, hi = getattr(self, name)
            _check(lo < hi, f"model.{name}", "[low, high] with low < high")
        _check(len(self.cnn_channels) >= 1, "model.cnn_channels", "at least one stage")
        _check(0.0 <= self.dropout < 1.0, "model.dropout", "in [0, 1)")


@dataclass(frozen=True)
class LossConfig:
    """Hungarian matching costs and loss weights (DETR3D / BEVFormer values, as the paper)."""

    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    cls_weight: float = 2.0
    bbox_weight: float = 0.25
    match_cls_cost: float = 2.0
    match_bbox_cost: float = 0.25
    aux_loss: bool = True  # losses on every decoder layer, not only the last
    persp_cls_weight: float = 1.0  # perspective head (model.perspective_aux): focal loss on the feature cells
    persp_depth_weight: float = 0.25  # perspective head: L1 on the centre depth, metres
    bev_cls_weight: float = 1.0  # BEV-cell head (model.bev_aux): focal loss on the cells holding a box centre
    bev_box_weight: float = 0.25  # BEV-cell head: L1 on the box code (centre relative to the cell), as bbox_weight
    depth_weight: float = 3.0  # bevdepth, model.dense_depth_aux: BCE of the depth bins against the depth images
    #   (BEVDepth's 3.0; 0: none, and the build needs no depth; dense_depth_aux needs > 0); the train split reads
    #   depth ('m3d2 build --with-depth'), nothing else does

    def __post_init__(self):
        _check(self.depth_weight >= 0, "loss.depth_weight", ">= 0")


@dataclass(frozen=True)
class DataConfig:
    """What is read from the shards and how: image size fed to the network, splits, loader workers."""

    image_size: tuple[int, int] = (1024, 1280)  # (H, W) the six images are resized to; K scaled alike
    train_split: str = "train"
    val_split: str = "val_unseen"
    filter_to_range: bool = True  # drop training boxes whose centre lies outside the BEV range
    max_rotation: float = 0.0  # degrees; train split: turn the ego frame by U(-max, max) about +z (0: off)
    mirror_prob: float = 0.0  # train split: mirror y -> -y (images flipped) with this probability
    num_workers: int = 2

    def __post_init__(self):
        _check(min(self.image_size) >= 8, "data.image_size", "[H, W] of at least 8 pixels")
        _check(0.0 <= self.max_rotation <= 180.0, "data.max_rotation", "degrees in [0, 180]")
        _check(0.0 <= self.mirror_prob <= 1.0, "data.mirror_prob", "a probability in [0, 1]")
        _check(self.num_workers >= 0, "data.num_workers", ">= 0")


@dataclass(frozen=True)
class OptimConfig:
    """AdamW with linear warm-up then cosine decay, gradient clipping."""

    lr: float = 1e-4
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.999)
    backbone_lr_mult: float = 1.0
    warmup_steps: int = 500
    min_lr_ratio: float = 1e-3  # the cosine ends at lr * min_lr_ratio
    grad_clip: float = 35.0  # max gradient norm; 0 disables

    def __post_init__(self):
        _check(self.lr > 0, "optim.lr", "> 0")
        _check(self.warmup_steps >= 0, "optim.warmup_steps", ">= 0")


@dataclass(frozen=True)
class TrainConfig(runtime_config.TrainConfig):
    """The run's length, periods, seed, device, precision, budget (:class:`bsg.runtime.config.TrainConfig`) and
    which validation metric selects ``best.pt``."""

    max_steps: int = 200_000
    eval_every: int = 5000
    select_metric: str = "mAP@0.25"  # best.pt maximises this val metric (val loss when m3d2 eval is missing)


@dataclass(frozen=True)
class DetConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self):
        _check(
            not self.model.dense_depth_aux or self.loss.depth_weight > 0,
            "loss.depth_weight",
            "> 0 with model.dense_depth_aux (its depth head learns from nothing else)",
        )


def key_dict(data: dict) -> dict:
    """What names a detector run (bsg.experiments.det_table.run_key) and a store (bsg.features.identity): a config
    as a plain dict (:func:`to_dict`'s) without the fields added later that hold their former value
    (:data:`bsg.runtime.migrations.DETECTOR`; a copy, the input is not changed)."""
    return DETECTOR.key_view(data)


def from_dict(data: dict, source: str = "<dict>") -> DetConfig:
    """Build a :class:`DetConfig` from a nested dict; unknown sections/keys and wrong types are errors."""
    return runtime_config.from_dict(DetConfig, data, source)


def from_saved(data: dict, source: str = "<dict>") -> DetConfig:
    """The config of a saved run (a checkpoint's, a run's ``config.yaml``): :func:`from_dict` of it upgraded to the
    current schema (:data:`bsg.runtime.migrations.DETECTOR`: each field it lacks at its former value)."""
    return from_dict(DETECTOR.upgrade(data), source)


def load_config(path: str | os.PathLike | None = None, overrides: typing.Sequence[str] = ()) -> DetConfig:
    """Read a YAML detector config (defaults when ``path`` is None) and apply ``section.key=value`` overrides."""
    return runtime_config.load_config(DetConfig, path, overrides)
