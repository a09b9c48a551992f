"""Training engine on the in-memory toy reader: overfitting, exact resume, DDP == one process, NaN stop."""

import argparse
import json

import ddp_spawn
import numpy as np
import pytest
import torch

from bsg.cli import main as bsg_main
from bsg.det.checkpoint import load_checkpoint, load_model
from bsg.det.config import load_config
from bsg.det.data import DetectionDataset, collate
from bsg.det.engine import NonFiniteLoss, train
from bsg.det.postprocess import postprocess
from bsg.det.toy import ToyReader
from m3d2.geometry import wrap_half_pi

QUIET = {"progress": False, "echo": lambda s: None}


def losses(run):
    return [(r["step"], r["loss"]) for r in map(json.loads, open(run / "log.jsonl")) if "loss" in r]


# sincos4 (the quarter-turn form) converges more slowly on the toy's randomly turned boxes: loss 0.077x at 160 steps,
# 0.001x at 240 (sincos and sincos2: 0.003x at 160)
@pytest.mark.parametrize(
    "yaw_code, steps, decoder",
    [("sincos", 160, []), ("sincos4", 240, []), ("sincos", 160, ["model.decoder_attention=global"]),
     ("sincos", 160, ["model.decoder_image_attention=true"])],
)  # fmt: skip
def test_overfit_recovers_the_boxes(tmp_path, yaw_code, steps, decoder):
    torch.set_num_threads(1)
    reader = ToyReader({"train": 2}, image_size=(48, 64), max_boxes=3, classes=(0, 6, 9), seed=1)
    cfg = load_config(
        "det_tiny",
        [
            f"train.max_steps={steps}",
            "train.log_every=10",
            "train.eval_every=1000",
            "train.ckpt_every=1000",
            "optim.lr=5e-3",
            "optim.warmup_steps=10",
            f"model.yaw_code={yaw_code}",
            *decoder,
        ],
    )
    train(cfg, reader, tmp_path, **QUIET)
    curve = losses(tmp_path)
    assert curve[-1][1] < 0.1 * curve[0][1]
    model, cfg = load_model(tmp_path / "last.pt")
    ds = DetectionDataset(reader, reader.keys("train"), cfg.data.image_size, cfg.model.yaw_code)
    batch = collate([ds[i] for i in range(len(ds))])
    with torch.no_grad():
        out = model(batch["K"], batch["cam2ego"], images=batch["images"])
    for det, target in zip(postprocess(out["logits"][-1], out["codes"][-1], 12, cfg.model.yaw_code), batch["targets"]):
        confident = det.scores > 0.3
        assert confident.sum() == len(target["labels"])  # one confident detection per box, no extras
        for label, box in zip(target["labels"].numpy(), target["boxes"].numpy()):
            same = confident & (det.labels == label)
            dist = np.linalg.norm(det.boxes[same, :3] - box[:3], axis=1)
            assert dist.min() < 0.25, (label, box, det.boxes[same])
            size, yaw = det.boxes[same][np.argmin(dist), 3:6], det.boxes[same][np.argmin(dist), 6]
            np.testing.assert_allclose(size, box[3:6], rtol=0.3)  # canonical: dx >= dy whatever the code
            assert abs(wrap_half_pi(yaw - box[6])) < 0.3, (yaw, box)


# dropout and the augmentation draw random numbers: resume must restore both streams
AUGMENT = ["data.max_rotation=180", "data.mirror_prob=0.5"]
TINY_RUN = ["model.dropout=0.1", "train.max_steps=10", "train.ckpt_every=3", "train.eval_every=4", *AUGMENT]


def test_resume_is_exact(tmp_path):
    torch.set_num_threads(1)
    reader = ToyReader({"train": 4, "val_unseen": 2}, image_size=(48, 64))
    cfg = load_config("det_tiny", TINY_RUN)
    train(cfg, reader, tmp_path / "a", **QUIET)
    train(cfg, reader, tmp_path / "b", stop_after=7, **QUIET)  # "interrupted" mid-epoch, between checkpoints
    assert load_checkpoint(tmp_path / "b" / "last.pt")["step"] == 7
    with pytest.raises(Exception, match="--resume"):
        train(cfg, reader, tmp_path / "b", **QUIET)
    train(cfg, reader, tmp_path / "b", resume=True, **QUIET)
    a, b = losses(tmp_path / "a"), losses(tmp_path / "b")
    assert [s for s, _ in a] == list(range(1, 11)) and a == b  # bit-identical loss curves
    val = [
        [(r["step"], r["val/loss"]) for r in map(json.loads, open(tmp_path / x / "log.jsonl")) if "val/loss" in r]
        for x in ("a", "b")
    ]
    assert val[0] == val[1] and len(val[0]) == 3  # steps 4, 8 and the end
    sa, sb = (load_checkpoint(tmp_path / x / "last.pt")["model"] for x in ("a", "b"))
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert load_checkpoint(tmp_path / "a" / "best.pt")["best"]["metric"] == "val/loss"


def test_a_run_saved_before_a_field_existed_rebuilds_and_resumes_as_trained(tmp_path):
    """A checkpoint written before model.decoder_attention existed (every such run had the global decoder, today's
    default is deformable) loads with the global decoder and resumes under it; resuming it as deformable is an
    error naming the field."""
    from bsg.det.train import add_arguments, resolve
    from bsg.runtime.migrations import DETECTOR

    torch.set_num_threads(1)
    reader = ToyReader({"train": 4, "val_unseen": 2}, image_size=(48, 64))
    old = load_config("det_tiny", [*TINY_RUN, "model.decoder_attention=global"])
    train(old, reader, tmp_path / "a", **QUIET)
    train(old, reader, tmp_path / "b", stop_after=6, **QUIET)
    ckpt = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    for added in DETECTOR.steps:
        del ckpt["config"][added.section][added.name]  # as written before the fields existed
    torch.save(ckpt, tmp_path / "b" / "last.pt")

    model, cfg = load_model(tmp_path / "b" / "last.pt")
    assert cfg == old and load_config("det_tiny").model.decoder_attention == "deformable"
    model.load_state_dict(load_checkpoint(tmp_path / "a" / "last.pt")["model"])  # the global decoder's weights
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert resolve(parser.parse_args(["--shards", "x", "--out", str(tmp_path / "b"), "--resume"])) == old
    with pytest.raises(Exception, match="model.decoder_attention"):
        train(load_config("det_tiny", TINY_RUN), reader, tmp_path / "b", resume=True, **QUIET)
    train(old, reader, tmp_path / "b", resume=True, **QUIET)
    assert losses(tmp_path / "a") == losses(tmp_path / "b")


# the dense auxiliary losses normalise by counts over the global batch too
DENSE = ["model.perspective_aux=true", "model.bev_aux=true", *AUGMENT]


def _ddp_worker(rank, world, port, out):
    ddp_spawn.join_env(rank, world, port)
    torch.set_num_threads(1)
    reader = ToyReader({"train": 4, "val_unseen": 2}, image_size=(48, 64))
    cfg = load_config("det_tiny", ["train.max_steps=6", "train.batch_size=1", "train.device=cpu", *DENSE])
    train(cfg, reader, out, **QUIET)


def test_ddp_two_processes_equal_one_process_with_the_global_batch(tmp_path):
    """Gloo DDP over 2 processes x batch 1 follows the loss curve of 1 process x batch 2 (same samples per step,
    gradients averaged, losses normalised by the global number of boxes)."""
    ddp_spawn.require_gloo()
    ddp_spawn.spawn(_ddp_worker, (2, ddp_spawn.free_ports(1)[0], str(tmp_path / "ddp")), nprocs=2)
    torch.set_num_threads(1)
    reader = ToyReader({"train": 4, "val_unseen": 2}, image_size=(48, 64))
    cfg = load_config("det_tiny", ["train.max_steps=6", "train.batch_size=2", *DENSE])
    train(cfg, reader, tmp_path / "one", **QUIET)
    ddp, one = losses(tmp_path / "ddp"), losses(tmp_path / "one")
    assert [s for s, _ in ddp] == [s for s, _ in one] == list(range(1, 7))
    np.testing.assert_allclose([v for _, v in ddp], [v for _, v in one], rtol=1e-4)
    assert len(load_checkpoint(tmp_path / "ddp" / "last.pt")["rng"]) == 2


class NaNReader(ToyReader):
    def sample(self, scan, viewpoint, images=True):
        s = super().sample(scan, viewpoint, images)
        s.K[:, 0, 0] = np.nan  # a corrupt calibration: every projection, feature and loss turns NaN
        return s


def test_non_finite_loss_stops_with_a_clear_message(tmp_path):
    reader = NaNReader({"train": 2}, image_size=(48, 64))
    with pytest.raises(NonFiniteLoss, match="step 1: non-finite loss"):
        train(load_config("det_tiny"), reader, tmp_path, **QUIET)


def test_cli_reports_bad_input(tmp_path, capsys):
    assert (
        bsg_main(["train-det", "--shards", str(tmp_path / "missing"), "--config", "det_tiny", "--out", str(tmp_path)])
        == 2
    )
    assert bsg_main(["train-det", "--shards", str(tmp_path), "--config", "nope.yaml", "--out", str(tmp_path)]) == 2
    assert (
        bsg_main(
            [
                "train-det",
                "--shards",
                str(tmp_path),
                "--config",
                "det_tiny",
                "--set",
                "model.num_z=x",
                "--out",
                str(tmp_path),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "config file not found" in err and "model.num_z" in err
