"""A corrupt colour JPEG or depth PNG read by train-det, predict, extract-* or show-det: one line naming the file on
stderr, exit 2, no traceback, no output written, with DataLoader worker processes or without."""

import struct
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from build_fixtures import build, copy_world

from bsg.cli import main as bsg_main
from bsg.det.config import load_config, to_dict
from bsg.det.model import build_model
from bsg.runtime.checkpoint import save_checkpoint
from bsg.runtime.sampler import ResumableSampler
from bsg.runtime.worker_errors import WorkerInputError
from m3d2.errors import FormatError
from m3d2.io.images import color_image_name, depth_image_name, read_depth, write_depth
from m3d2.io.layout import ScanPaths
from m3d2.shards import ShardReader

TRAIN = ["--config", "det_tiny", "--no-progress", "--set", "train.max_steps=2", "--set", "train.eval_every=1000",
         "--set", "train.ckpt_every=1000"]  # fmt: skip


def spoil_idat(path: Path, fix_crc: bool = True) -> None:
    """Flip every byte of the first IDAT chunk: the chunk structure stays sound (so 'm3d2 build' takes the file),
    the pixel data no longer inflates; ``fix_crc`` recomputes the chunk's CRC so only the decoder can tell."""
    data = bytearray(path.read_bytes())
    pos = 8
    while data[pos + 4 : pos + 8] != b"IDAT":
        pos += 12 + struct.unpack(">I", data[pos : pos + 4])[0]
    n = struct.unpack(">I", data[pos : pos + 4])[0]
    body = bytes(b ^ 0x5A for b in data[pos + 8 : pos + 8 + n])
    data[pos + 8 : pos + 8 + n] = body
    if fix_crc:
        data[pos + 8 + n : pos + 12 + n] = struct.pack(">I", zlib.crc32(b"IDAT" + body))
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def spoilt(tiny_world, tmp_path_factory):
    """A --with-depth build of a copy of the tiny world whose train scan's depth PNGs of camera i1_0 do not decode
    (``depth_png``: the first one the sampler draws, relative to the scans folder); after the build, three JPEGs
    are spoilt: camera i1_0 of that first train viewpoint (cut to 200 bytes), camera i1_0 of the first val_unseen
    viewpoint (garbage) and its camera i0_3 (cut in half)."""
    root = tmp_path_factory.mktemp("spoilt")
    world = copy_world(tiny_world, root / "world")
    scans = world / "v1" / "scans"
    train_scan = (world / "splits" / "train.txt").read_text().split()[0]
    for png in ScanPaths(scans, train_scan).depth_dir.glob("*_d1_0.png"):
        spoil_idat(png)
    build(world, root / "build", with_depth=True)
    reader = ShardReader(root / "build")
    keys = reader.keys("train")
    train_key = keys[next(iter(ResumableSampler(len(keys), load_config("det_tiny").train.seed)))]
    assert train_key[0] == train_scan
    val_key = reader.keys("val_unseen")[0]
    train_jpg = reader.image_paths(*train_key)[0]
    val_jpg = reader.image_paths(*val_key)[0]
    pano_jpg = ScanPaths(scans, val_key[0]).color_dir / color_image_name(val_key[1], 0, 3)
    train_jpg.write_bytes(train_jpg.read_bytes()[:200])
    val_jpg.write_bytes(b"not a JPEG " * 40)
    pano_jpg.write_bytes(pano_jpg.read_bytes()[: pano_jpg.stat().st_size // 2])
    torch.manual_seed(0)
    cfg = load_config("det_tiny")
    ckpt = root / "best.pt"
    save_checkpoint(ckpt, kind="det", config=to_dict(cfg), model=build_model(cfg).state_dict())
    depth_png = ScanPaths(scans, train_key[0]).depth_dir.relative_to(scans) / depth_image_name(train_key[1], 1, 0)
    return SimpleNamespace(build=root / "build", clean_scans=tiny_world / "v1" / "scans", ckpt=ckpt, val=val_key,
                           train_jpg=train_jpg, val_jpg=val_jpg, pano_jpg=pano_jpg, depth_png=depth_png)


def assert_one_line(capfd, command: str, path: Path, expected: str) -> None:
    """stderr (file descriptor 2, worker processes and C libraries included) is one error line naming ``path``."""
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"bsg {command}: error: {path}") and f"expected {expected}" in err, err


@pytest.mark.parametrize("workers", [0, 2])
def test_train_det_names_a_corrupt_jpeg(spoilt, tmp_path, capfd, workers):
    torch.set_num_threads(1)
    run = tmp_path / "run"
    argv = ["train-det", "--shards", str(spoilt.build), "--out", str(run), *TRAIN, "--set",
            f"data.num_workers={workers}"]  # fmt: skip
    capfd.readouterr()
    assert bsg_main(argv) == 2
    assert_one_line(capfd, "train-det", spoilt.train_jpg, "a readable image header")
    assert not (run / "last.pt").exists()


def test_train_det_names_a_corrupt_depth_png(spoilt, tmp_path, capfd):
    torch.set_num_threads(1)
    run = tmp_path / "run"
    argv = ["train-det", "--shards", str(spoilt.build), "--scans", str(spoilt.clean_scans), "--out", str(run), *TRAIN,
            "--set", "model.view_transformer=bevdepth", "--set", "data.num_workers=2"]  # fmt: skip
    capfd.readouterr()
    assert bsg_main(argv) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "libpng" not in err, err
    source = spoilt.clean_scans / spoilt.depth_png  # the --scans folder's file; the build holds the corrupt copy
    assert err.startswith(f"bsg train-det: error: {source} (copied into {spoilt.build / 'depth'}"), err
    assert "expected a decodable PNG" in err


@pytest.mark.parametrize("workers", [0, 2])
def test_predict_names_a_corrupt_jpeg_and_writes_nothing(spoilt, tmp_path, capfd, workers):
    out = tmp_path / "p.parquet"
    argv = ["predict", "--ckpt", str(spoilt.ckpt), "--shards", str(spoilt.build), "--split", "val_unseen",
            "--workers", str(workers), "--no-progress", "-o", str(out)]  # fmt: skip
    capfd.readouterr()
    assert bsg_main(argv) == 2
    assert_one_line(capfd, "predict", spoilt.val_jpg, "a readable image header")
    assert not out.exists()


@pytest.mark.parametrize("command, spoilt_file, expected", [
    ("extract-bev", "val_jpg", "a readable image header"),
    ("extract-pano", "pano_jpg", "a decodable image"),
    ("extract-objects", "val_jpg", "a readable image header"),
])  # fmt: skip
def test_extractors_name_a_corrupt_jpeg_and_write_no_store(spoilt, tmp_path, capfd, command, spoilt_file, expected):
    out = tmp_path / "store"
    argv = [command, "--ckpt", str(spoilt.ckpt), "--shards", str(spoilt.build), "--split", "val_unseen",
            "--workers", "2", "--no-progress", "-o", str(out)]  # fmt: skip
    capfd.readouterr()
    assert bsg_main(argv) == 2
    assert_one_line(capfd, command, getattr(spoilt, spoilt_file), expected)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_show_det_names_a_corrupt_jpeg(spoilt, tmp_path, capfd):
    out = tmp_path / "show.png"
    argv = ["show-det", "--ckpt", str(spoilt.ckpt), "--shards", str(spoilt.build), "--scan", spoilt.val[0],
            "--viewpoint", spoilt.val[1], "-o", str(out)]  # fmt: skip
    capfd.readouterr()
    assert bsg_main(argv) == 2
    assert_one_line(capfd, "show-det", spoilt.val_jpg, "a readable image header")
    assert not out.exists()


def test_worker_error_keeps_its_one_line_message():
    # what DataLoader's ExceptionWrapper.reraise() builds in the main process from a worker's exception
    line = "/x/a_i1_0.jpg: field 'colour image': expected a decodable image, got 'corrupt data'"
    text = (f"Caught WorkerInputError in DataLoader worker process 1.\nOriginal Traceback (most recent call last):\n"
            f'  File "worker.py", line 1, in <module>\nbsg.runtime.worker_errors.WorkerInputError: {line}\n')
    assert str(WorkerInputError(text)) == line and str(WorkerInputError(line)) == line


@pytest.mark.parametrize("fix_crc, expected", [(True, "a decodable PNG"), (False, "a matching CRC")])
def test_a_corrupt_depth_png_is_one_quiet_line(tmp_path, capfd, fix_crc, expected):
    path = tmp_path / "p_d1_0.png"
    write_depth(path, np.linspace(0.5, 4.0, 48 * 64).reshape(48, 64))
    spoil_idat(path, fix_crc)
    with pytest.raises(FormatError, match=f"expected {expected}") as e:
        read_depth(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    assert capfd.readouterr().err == ""  # libpng under OpenCV would print its own error line
