"""``--device`` and ``train.device``: a device this machine or this torch lacks is one line, exit 2, nothing written.

The CUDA and MPS branches are tested on a CPU-only torch by patching what torch reports about the machine.
"""

from __future__ import annotations

import pytest
import torch

from bsg.cli import main as bsg
from bsg.runtime.config import is_device_name
from bsg.runtime.distributed import resolve_device
from m3d2.errors import InputError


@pytest.fixture
def no_gpu(monkeypatch):
    """A torch without CUDA and without MPS, whatever this machine has."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 0)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)
    monkeypatch.setattr(torch.version, "cuda", None)


@pytest.fixture
def two_gpus(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)
    monkeypatch.delenv("LOCAL_RANK", raising=False)


def message(name: str, option: str = "--device") -> str:
    with pytest.raises(InputError) as e:
        resolve_device(name, option)
    return str(e.value)


def test_device_names():
    for name in ("auto", "cpu", "cuda", "cuda:0", "cuda:12", "mps"):
        assert is_device_name(name), name
    for name in ("", "CPU", "gpu", "cuda:", "cuda:-1", "cuda:x", "cuda:1:2", "cuda:\u0661", "cpu:0", " cpu"):
        assert not is_device_name(name), name


def test_cpu_and_auto_without_gpu(no_gpu):
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == torch.device("cpu")


def test_cuda_without_cuda_names_the_torch(no_gpu):
    text = message("cuda")
    assert text == f"--device cuda: this torch has no CUDA (torch {torch.__version__}); use --device cpu or auto"
    assert "--device cuda:1: this torch has no CUDA" in message("cuda:1")


def test_cuda_build_without_a_visible_gpu(no_gpu, monkeypatch):
    monkeypatch.setattr(torch.version, "cuda", "12.4")
    assert "(built for CUDA 12.4) sees no CUDA device; use --device cpu or auto" in message("cuda")


def test_config_field_is_named_as_written(no_gpu):
    text = message("cuda", "train.device")
    assert text.startswith("train.device=cuda: this torch has no CUDA")
    assert text.endswith("use train.device=cpu or auto")


def test_mps_without_mps(no_gpu):
    assert message("mps").startswith("--device mps: this torch sees no MPS (Apple GPU) device")


def test_unknown_name_lists_what_is_usable(no_gpu):
    assert (
        message("tpu")
        == "--device tpu: unknown device (expected auto, cpu, cuda, cuda:N or mps; usable here: auto, cpu)"
    )


def test_with_two_gpus(two_gpus, monkeypatch):
    assert resolve_device("auto") == torch.device("cuda", 0)
    assert resolve_device("cuda") == torch.device("cuda", 0)
    assert resolve_device("cuda:1") == torch.device("cuda", 1)
    assert message("cuda:2") == "--device cuda:2: this machine has 2 CUDA device(s), cuda:0 to cuda:1"
    assert message("gpu").endswith("usable here: auto, cpu, cuda:0, cuda:1)")
    monkeypatch.setenv("LOCAL_RANK", "1")  # torchrun's second process
    assert resolve_device("cuda") == torch.device("cuda", 1)
    assert resolve_device("auto") == torch.device("cuda", 1)
    monkeypatch.setenv("LOCAL_RANK", "2")
    assert "LOCAL_RANK is 2 but this machine has 2 CUDA device(s)" in message("auto")


def test_mps_when_present(no_gpu, monkeypatch):
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: True)
    assert resolve_device("mps") == torch.device("mps")
    assert message("tpu").endswith("usable here: auto, cpu, mps)")


def _commands(tmp):
    """The command line of every command that takes a device, writing to ``tmp/out``; no input needs to exist."""
    ckpt, build, out = str(tmp / "best.pt"), str(tmp / "build"), str(tmp / "out")
    nav = ["--dataset", "r2r", "--data", str(tmp / "world"), "--bev", str(tmp / "bev"), "--pano", str(tmp / "pano")]
    return {
        "train-det": ["train-det", "--shards", build, "--config", "det_tiny", "--out", out],
        "train-nav": ["train-nav", *nav, "--config", "nav_demo", "--out", out],
        "pretrain": ["pretrain", *nav, "--config", "pretrain_demo", "--out", out],
        "navigate": ["navigate", "--ckpt", ckpt, *nav, "-o", out],
        "predict": ["predict", "--ckpt", ckpt, "--shards", build, "-o", out],
        "extract-bev": ["extract-bev", "--ckpt", ckpt, "--shards", build, "-o", out],
        "extract-pano": ["extract-pano", "--ckpt", ckpt, "--shards", build, "-o", out],
        "extract-objects": ["extract-objects", "--ckpt", ckpt, "--shards", build, "-o", out],
        "det-table": ["det-table", "--table", "z", "--shards", build, "--config", "det_tiny", "--out", out],
        "ablate": ["ablate", "--table", "decision", "--seeds", "1", *nav, "--out", out],
    }


# (command, the device as given)
DEVICE_FLAG = [
    (name, device) for name in ("navigate", "predict", "extract-bev", "extract-pano", "extract-objects")
    for device in ("cuda", "cuda:1", "mps", "tpu")
]  # fmt: skip
CONFIG_FIELD = [
    (name, device) for name in ("train-det", "train-nav", "pretrain", "det-table", "ablate")
    for device in ("cuda", "cuda:1", "mps")
]  # fmt: skip


@pytest.mark.parametrize(("command", "device"), DEVICE_FLAG)
def test_device_flag_is_one_line(command, device, tmp_path, capsys, no_gpu):
    (tmp_path / "world" / "connectivity").mkdir(parents=True)
    argv = _commands(tmp_path)[command]
    assert bsg([*argv, "--device", device]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"bsg {command}: error: --device {device}: "), err
    assert err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("command", "device"), CONFIG_FIELD)
def test_train_device_is_one_line(command, device, tmp_path, capsys, no_gpu):
    (tmp_path / "world" / "connectivity").mkdir(parents=True)
    (tmp_path / "pano").mkdir()  # bsg ablate checks its stores exist before it looks at the configs
    (tmp_path / "bev").mkdir()
    argv = _commands(tmp_path)[command]
    assert bsg([*argv, "--set", f"train.device={device}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"bsg {command}: error: train.device={device}: "), err
    assert err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


def test_train_device_of_another_form_is_a_config_error(tmp_path, capsys):
    argv = _commands(tmp_path)["train-det"]
    assert bsg([*argv, "--set", "train.device=tpu"]) == 2
    err = capsys.readouterr().err
    assert err == "bsg train-det: error: config field 'train.device': expected auto, cpu, cuda, cuda:N or mps\n"


def test_device_flag_help_says_what_auto_picks(capsys):
    with pytest.raises(SystemExit):
        bsg(["navigate", "--help"])
    assert "auto (default): the GPU when this torch sees CUDA" in " ".join(capsys.readouterr().out.split())
