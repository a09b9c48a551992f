"""Device readiness without a GPU: training runs (one step, its validation, its checkpoints) of the detector, the
navigator (R2R, REVERIE) and its pretraining, and the detector's inference (predict with test-time augmentation,
extract-bev), with the model and every input on torch's ``meta`` device.

A tensor made on the CPU by mistake (``torch.zeros(n)`` without ``device=``) and then combined with the model's
tensors stops a GPU run; here the same mix meets meta tensors, and :class:`OnMeta` turns it into an error.

What torch 2.13 checks by itself on meta (tested below, ``test_the_harness_*``): elementwise ops, ``torch.where``,
``cat`` / ``stack``, ``masked_fill`` and ``cross_entropy`` reject a CPU tensor; but ``matmul`` / ``linear``,
``embedding``, ``index_select``, ``gather``, ``scatter`` and ``index_put``'s values take one silently, where CUDA
rejects them. :class:`OnMeta` therefore applies CUDA's rule to every op that reads a meta tensor: no other tensor
may be on the CPU, except a 0-dim one (a scalar, which CUDA kernels accept) and the index tensors of advanced
indexing (``x[idx]``, ``x[idx] = v``: CUDA moves them); copies between devices (``.to``, ``.cpu()``, ``copy_``)
are allowed.

A meta tensor has no values, so :class:`OnMeta` answers every read with a fixed value of the right shape: ``.item()``
/ ``float()`` / ``int()`` 0, ``bool()`` True, ``.cpu()`` / ``.tolist()`` zeros; a boolean mask selects every element
(torch's ``meta_nonzero_assume_all_nonzero``). ``.numpy()`` of a meta tensor still fails, as it does on a CUDA
tensor. Control flow goes on, but data-dependent branches take one side: student forcing samples action 0 (stop) at
its first step, greedy validation stops at once, targets built from ``.cpu()`` copies see zero boxes. torch has no
autocast for meta: the forward runs in float32 (bfloat16 autocast, a question of dtypes, is not exercised here), and
DDP, CUDA kernels and memory are not either; nor are R4R, ``bsg navigate`` beyond the validation's greedy rollouts,
extract-pano / extract-objects.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json

import cv2
import numpy as np
import pytest
import torch
import torch.fx.experimental._config as fx_config
import torch.nn.functional as F
from nav_fixtures import TINY_NAVIGATOR, FakeBev, FakePano
from pretrain_fixtures import FakeObjects
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_leaves
from torch.utils.data import DataLoader

from bsg.det import engine as det_engine
from bsg.det.config import load_config as det_config
from bsg.det.data import build_dataset, collate
from bsg.det.model import build_model
from bsg.det.predict import predict
from bsg.det.toy import ToyReader
from bsg.det.tta import TestTimeAugment
from bsg.nav.world import NavWorld
from bsg.navigator import engine as nav_engine
from bsg.navigator import pretrain as pretrain_engine
from bsg.navigator.agent import Agent, Stores
from bsg.navigator.config import load_config as nav_config
from bsg.navigator.pretrain_config import load_config as pretrain_config
from bsg.writers.bev import extract
from m3d2.synth.world import SynthConfig, synth_world

aten = torch.ops.aten
META = torch.device("meta")
INDEXING = (aten.index.Tensor, aten.index_put.default, aten.index_put_.default, aten._index_put_impl_.default)
TRANSFERS = (aten._to_copy.default, aten.copy_.default)
QUIET = {"progress": False, "echo": lambda s: None}


class DeviceMix(RuntimeError):
    """An op read a meta tensor together with a CPU tensor that CUDA would reject."""


class OnMeta(TorchDispatchMode):
    """Check every op that reads a meta tensor for CPU tensors (CUDA's rule), and answer reads of meta values with
    fixed ones (see the module docstring); ``answered`` counts the answers, by op."""

    def __init__(self):
        super().__init__()
        self.answered: dict[str, int] = {}

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        tensors = [t for t in tree_leaves((args, kwargs)) if isinstance(t, torch.Tensor)]
        if not any(t.is_meta for t in tensors):
            return func(*args, **kwargs)
        if func not in TRANSFERS:
            indices = {id(t) for t in tree_leaves(args[1])} if func in INDEXING else set()  # x[idx], x[idx] = v
            cpu = [tuple(t.shape) for t in tensors if t.device.type == "cpu" and t.dim() > 0 and id(t) not in indices]
            if cpu:
                raise DeviceMix(f"{func}: meta tensors with CPU tensors of shapes {cpu} (a GPU rejects this)")
        source = args[0]
        if func is aten._local_scalar_dense.default:  # .item(), float(), int(), bool()
            return self._answer(func, True if source.dtype == torch.bool else 0.0 if source.is_floating_point() else 0)
        to = kwargs.get("device")
        if func is aten._to_copy.default and source.is_meta and to is not None and torch.device(to).type == "cpu":
            return self._answer(func, torch.zeros(source.shape, dtype=kwargs.get("dtype") or source.dtype))
        if func is aten.copy_.default and not source.is_meta:  # a CPU tensor filled from a meta one
            return self._answer(func, source.zero_())
        return func(*args, **kwargs)

    def _answer(self, func, value):
        self.answered[str(func)] = self.answered.get(str(func), 0) + 1
        return value


def _autocast(real):
    def autocast(device_type, *args, **kwargs):  # torch has no autocast for meta: float32
        return contextlib.nullcontext() if device_type == "meta" else real(device_type, *args, **kwargs)

    return autocast


@pytest.fixture
def on_meta(monkeypatch):
    """Runs whose config says ``train.device`` run on meta, under :class:`OnMeta`."""
    torch.set_num_threads(1)
    for module in (det_engine, nav_engine, pretrain_engine):
        monkeypatch.setattr(module, "resolve_device", lambda name, option="": META)
    monkeypatch.setattr(torch, "autocast", _autocast(torch.autocast))
    with fx_config.patch(meta_nonzero_assume_all_nonzero=True), OnMeta() as mode:
        yield mode


# -- the harness: what it rejects and what it lets through ---------------------------------------------------------
def _mixes():
    m, idx = torch.zeros(4, 3, device=META), torch.tensor([0, 2])
    return {
        "add": lambda: m + torch.zeros(3),
        "cat": lambda: torch.cat([m, torch.zeros(1, 3)]),
        "matmul": lambda: m @ torch.zeros(3, 2),
        "linear": lambda: F.linear(torch.zeros(2, 3), m),
        "embedding": lambda: F.embedding(idx, m),
        "index_select": lambda: m.index_select(0, idx),
        "gather": lambda: m.gather(0, torch.zeros(4, 3, dtype=torch.long)),
        "scatter": lambda: m.scatter(0, torch.zeros(4, 3, dtype=torch.long), m),
        "index_put values": lambda: m.index_put_((idx,), torch.ones(2, 3)),
        "one-element vector": lambda: m + torch.zeros(1),
    }


@pytest.mark.parametrize("name", list(_mixes()))
def test_the_harness_rejects_what_a_gpu_rejects(on_meta, name):
    with pytest.raises(RuntimeError, match="device|meta"):
        _mixes()[name]()


def test_torch_alone_lets_some_of_them_through_on_meta():
    allowed = [name for name, mix in _mixes().items() if _runs(mix)]
    assert allowed == ["matmul", "linear", "embedding", "index_select", "gather", "scatter", "index_put values"]


def _runs(f) -> bool:
    try:
        f()
    except RuntimeError:
        return False
    return True


def test_the_harness_lets_through_what_a_gpu_allows_and_answers_reads(on_meta):
    m, idx = torch.zeros(4, 3, device=META), torch.tensor([0, 2])
    assert (m + torch.tensor(2.0)).is_meta and torch.where(m > 0, m, 0.0).is_meta  # CPU scalars
    assert m[idx].shape == (2, 3) and m[torch.tensor([True, False, True, False])].shape == (2, 3)  # CPU indices
    m[idx] = torch.ones(2, 3, device=META)
    assert torch.zeros(3).to(META).is_meta and torch.empty(3).copy_(m[0]).tolist() == [0.0, 0.0, 0.0]
    assert m.sum().item() == 0.0 and m.long().sum().item() == 0 and bool(m.sum() > 0)
    assert m.cpu().numpy().shape == (4, 3) and m[0].tolist() == [0.0, 0.0, 0.0]
    assert m[m[:, 0] > 0].shape == (4, 3)  # a mask selects every element
    with pytest.raises(TypeError, match="meta"):
        m.numpy()  # as a CUDA tensor's .numpy()


# -- the runs -------------------------------------------------------------------------------------------------------
class ToyDepthReader(ToyReader):
    """:class:`~bsg.det.toy.ToyReader` with 16-bit depth PNGs (0.25 mm units) at 1-11 m: the bevdepth targets."""

    has_depth = True

    def sample(self, scan, viewpoint, images=True, depth=False):
        s = super().sample(scan, viewpoint, images)
        metres = np.random.default_rng(int(viewpoint[2:])).uniform(1.0, 11.0, (6, self.height, self.width))
        pngs = tuple(cv2.imencode(".png", np.round(d * 4000).astype(np.uint16))[1].tobytes() for d in metres)
        return dataclasses.replace(s, depth_png=pngs) if depth else s


DETECTORS = {
    "det_demo's switches": [
        "model.query_init=grid",
        "model.grid_query_z=[-1.0, 0.0]",
        "model.query_content=bev",
        "model.yaw_code=sincos2",
        "model.perspective_aux=true",
        "model.bev_aux=true",
        "model.dense_depth_aux=true",
        "data.max_rotation=180",
        "data.mirror_prob=0.5",
    ],
    "global decoder, image attention, aabb": [
        "model.decoder_attention=global",
        "model.decoder_image_attention=true",
        "model.box_mode=aabb",
        "model.yaw_code=sincos4",
    ],
    "bevdepth": ["model.view_transformer=bevdepth"],
}


def _run_json(out) -> dict:
    return json.loads((out / "run.json").read_text())


@pytest.mark.parametrize("name", list(DETECTORS))
def test_detector_step_and_validation_on_meta(on_meta, tmp_path, name):
    reader = ToyDepthReader({"train": 2, "val_unseen": 1}, image_size=(48, 64))
    cfg = det_config("det_tiny", ["train.max_steps=1", *DETECTORS[name]])
    summary = det_engine.train(cfg, reader, tmp_path, **QUIET)
    assert summary["finished"] and summary["best"]["metric"] == "val/loss"
    assert _run_json(tmp_path)["device"] == "meta"
    assert on_meta.answered["aten._to_copy.default"] > 0  # the matcher's cost matrix went to the CPU


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the fusion of test-time augmentation takes log(0) sizes
def test_detector_inference_on_meta(on_meta, tmp_path):
    """``bsg predict`` (with test-time augmentation) and ``bsg extract-bev`` of a model on meta."""
    reader = ToyReader({"val_unseen": 2}, image_size=(48, 64))
    cfg = det_config("det_tiny")
    model = build_model(cfg).to(META)
    loader = DataLoader(build_dataset(cfg, reader, reader.keys(), filter_to_range=False), 2, collate_fn=collate)
    tta = TestTimeAugment(turns=4, mirror=True)
    assert len(predict(model, loader, META, cfg.model.topk, cfg.model.yaw_code, progress=False, tta=tta)) == 2
    extract(model, cfg, reader, reader.keys(), tmp_path / "bev", float16=True, batch_size=2, workers=0, device=META,
            ckpt="best.pt", progress=False)  # fmt: skip
    assert (tmp_path / "bev" / "meta.json").exists()


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """One house at 16 x 12 (train and val_seen episodes; images are not read): 3 s to make."""
    root = tmp_path_factory.mktemp("meta_world")
    synth_world(root, SynthConfig(houses=1, width=16, height=12, r2r_paths_per_house=4, reverie_paths_per_house=2),
                progress=False)  # fmt: skip
    nav_world = NavWorld(root)
    return root, Stores(bev=FakeBev(nav_world), pano=FakePano(nav_world), objects=FakeObjects(nav_world))


NAV_RUN = [*TINY_NAVIGATOR, "train.max_steps=1", "train.batch_size=2", "data.val_split=val_seen", "data.val_episodes=2"]
NAVIGATORS = {
    "r2r": ("r2r", ["policy.fusion=learned", "policy.stop_at_current=true", "policy.progress_feature=true"]),
    "reverie": ("reverie", ["model.object_classes=true"]),
}


@pytest.mark.parametrize("name", list(NAVIGATORS))
def test_navigator_step_and_validation_on_meta(on_meta, world, tmp_path, name):
    """Teacher and student forcing rollouts, the loss, backward, the optimiser step, then greedy validation."""
    root, stores = world
    dataset, extra = NAVIGATORS[name]
    if dataset == "r2r":
        stores = Stores(bev=stores.bev, pano=stores.pano)
    summary = nav_engine.train(nav_config(None, [*NAV_RUN, *extra]), root, dataset, stores, tmp_path, **QUIET)
    assert summary["finished"] and summary["best"]["step"] == 1
    assert _run_json(tmp_path)["device"] == "meta"
    log = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert log[0]["steps_sf"] > 0 and "val/sr" in log[-1]


def test_pretraining_step_and_validation_on_meta(on_meta, world, tmp_path):
    """One step of one task, then the validation of every task (MLM, MRC, SAP-PM, OG)."""
    root, stores = world
    summary = pretrain_engine.pretrain(pretrain_config(None, NAV_RUN), root, "reverie", stores, tmp_path, **QUIET)
    assert summary["finished"]
    log = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert {"val/loss_mlm", "val/loss_mrc", "val/acc_sap", "val/loss_og"} <= set(log[-1])


def test_a_tensor_made_on_the_cpu_stops_the_run(on_meta, world, tmp_path, monkeypatch):
    """The agent's inputs made without ``device=``: the token ids meet the meta embedding (which meta alone lets
    through) and the run stops at once."""
    root, stores = world
    monkeypatch.setattr(Agent, "_t", lambda self, x, dtype=torch.float32: torch.as_tensor(np.asarray(x), dtype=dtype))
    with pytest.raises(DeviceMix, match="embedding"):
        nav_engine.train(
            nav_config(None, NAV_RUN), root, "r2r", Stores(bev=stores.bev, pano=stores.pano), tmp_path, **QUIET
        )
