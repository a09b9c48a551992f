"""``bsg extract-pano``: the 18 raw views of every viewpoint through an image backbone, pooled, into a pano store.

    bsg extract-pano --ckpt RUN/best.pt --shards BUILD [--scans V1_SCANS] -o pano_store/ [--float16]
                     [--batch-size B] [--workers W] [--device DEVICE] [--timm NAME [--timm-pretrained]]

For each viewpoint of the build: the 18 colour JPEGs ``<vp>_i<camera>_<yaw>.jpg`` of the panorama (camera 0..2 =
up / horizontal / down, yaw 0..5; view ``v = camera * 6 + yaw``) with their poses from the scan's ``.conf``, resized
to the detector's ``data.image_size``, through the trained detector's image backbone (or a ``timm`` model by
name), global-average-pooled to (18, D). Each view's angles are its optical axis (OpenCV camera +z) in the world.
The raw scans folder is the build's (its manifest), or ``--scans``. The layout and the reader are documented in
:mod:`bsg.features.pano`; :mod:`bsg.writers.objects` shares the backbone part (:func:`build_image_encoder`).
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from bsg.det.backbone import PIXEL_MEAN, PIXEL_STD
from bsg.det.checkpoint import load_model
from bsg.det.data import open_reader
from bsg.features.pano import camera_angles, write_pano_store
from bsg.runtime.distributed import resolve_device
from bsg.runtime.run import bar_interval, git_revision, provenance_path
from bsg.runtime.worker_errors import loader_batches, one_line_errors
from bsg.writers.arguments import add_writer_arguments
from m3d2.errors import FormatError, InputError
from m3d2.geometry import opengl_to_opencv
from m3d2.io.conf import read_conf
from m3d2.io.images import NUM_CAMERAS, NUM_YAWS, color_image_name, read_color
from m3d2.io.layout import ScanPaths

PANO_VIEWS = NUM_CAMERAS * NUM_YAWS  # 18


class ImageEncoder(nn.Module):
    """RGB uint8 images (M, 3, H, W) in [0, 255] -> feature maps (M, D, Hf, Wf) of ``body`` after the ImageNet
    normalisation (what both the detector's backbone and timm models expect)."""

    def __init__(self, body: nn.Module, dim: int):
        super().__init__()
        self.body, self.dim = body, dim
        self.register_buffer("mean", torch.tensor(PIXEL_MEAN).view(1, 3, 1, 1) * 255, persistent=False)
        self.register_buffer("std", torch.tensor(PIXEL_STD).view(1, 3, 1, 1) * 255, persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        out = self.body((images.float() - self.mean) / self.std)
        return out[-1] if isinstance(out, (list, tuple)) else out  # timm features_only returns a list


def build_image_encoder(ckpt: str | None, timm_name: str | None, timm_pretrained: bool = False
                        ) -> tuple[ImageEncoder, tuple[int, int] | None, str]:
    """The encoder, the checkpoint's ``data.image_size`` (None without a checkpoint) and a backbone name for meta.

    ``timm_name`` picks a ``timm`` model (``features_only``, last stage); else the detector's own backbone (its
    1x1 projection included, so D = ``model.embed_dim``). A detector trained on precomputed features has no
    image backbone: InputError.
    """
    image_size = None
    backbone = None
    if ckpt is not None:
        model, cfg = load_model(ckpt)
        image_size = tuple(cfg.data.image_size)
        backbone = cfg.model.backbone
    if timm_name is not None:
        try:
            timm = importlib.import_module("timm")
        except ImportError:
            raise InputError("--timm: needs the optional dependency timm: pip install '.[timm]'") from None
        try:
            body = timm.create_model(timm_name, pretrained=timm_pretrained, features_only=True, out_indices=(-1,))
        except RuntimeError as e:  # timm's "Unknown model"
            raise InputError(f"--timm {timm_name}: {str(e).splitlines()[0]}") from None
        dim = int(body.feature_info.channels()[-1])
        return ImageEncoder(body, dim).eval(), image_size, f"timm:{timm_name}" + (":pretrained" * timm_pretrained)
    if ckpt is None:
        raise InputError("give --ckpt (a detector checkpoint) or --timm NAME")
    if backbone == "precomputed":
        raise InputError(f"--ckpt {ckpt}: the detector reads precomputed features and has no image backbone "
                         f"(use --timm NAME)")
    return ImageEncoder(model.backbone, cfg.model.embed_dim).eval(), image_size, f"detector:{backbone}"


def resize_image(image: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """(H0, W0, 3) uint8 -> (H, W, 3), area interpolation when shrinking (as :func:`bsg.det.data.resize_views`)."""
    H, W = size_hw
    if image.shape[:2] == (H, W):
        return image
    interp = cv2.INTER_AREA if H < image.shape[0] else cv2.INTER_LINEAR
    return cv2.resize(image, (W, H), interpolation=interp)


def pano_views(scans_root: str | Path, keys: list[tuple[str, str]]) -> tuple[list[list[Path]], np.ndarray]:
    """The 18 colour image paths of every key and their (N, 18, 2) float32 [heading, elevation], from the
    scans' ``.conf`` files (one read per scan). A missing scan line raises FormatError naming the .conf."""
    paths, angles, confs = [], np.zeros((len(keys), PANO_VIEWS, 2), dtype=np.float32), {}
    for i, (scan, vp) in enumerate(keys):
        sp = ScanPaths(Path(scans_root), scan)
        if scan not in confs:
            confs[scan] = read_conf(sp.conf).by_color_name()
        by_color, row, poses = confs[scan], [], []
        for cam in range(NUM_CAMERAS):
            for yaw in range(NUM_YAWS):
                name = color_image_name(vp, cam, yaw)
                line = by_color.get(name)
                if line is None:
                    raise FormatError(sp.conf, None, "scan", f"a scan line for the image {name}", "none")
                row.append(sp.color_dir / name)
                poses.append(opengl_to_opencv(line.cam_to_world))
        paths.append(row)
        angles[i] = camera_angles(np.stack(poses))
    return paths, angles


class PanoImages(Dataset):
    """Item i: (18, 3, H, W) uint8 images of viewpoint i, in view order."""

    def __init__(self, paths: list[list[Path]], image_size: tuple[int, int]):
        self.paths, self.image_size = paths, tuple(image_size)

    def __len__(self) -> int:
        return len(self.paths)

    @one_line_errors
    def __getitem__(self, i: int) -> torch.Tensor:
        images = np.stack([resize_image(read_color(p), self.image_size) for p in self.paths[i]])
        return torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2)))


@torch.no_grad()
def pano_batches(encoder: ImageEncoder, loader, device, progress: bool = True):
    """Yield (b, 18, D) float32 numpy features (global average of each view's feature map), batch by batch."""
    for images in tqdm(loader_batches(loader), desc="extract-pano", total=len(loader), disable=not progress,
                       leave=False, mininterval=bar_interval()):
        B, V = images.shape[:2]
        f = encoder(images.to(device).flatten(0, 1))  # (B*V, D, Hf, Wf)
        yield f.float().mean(dim=(2, 3)).view(B, V, -1).cpu().numpy()


def extract_pano(encoder: ImageEncoder, scans_root, keys, out, *, image_size, float16: bool, batch_size: int,
                 workers: int, device, meta: dict, progress: bool = True) -> dict:
    """Write the pano store of ``keys`` to ``out``; returns its meta."""
    paths, angles = pano_views(scans_root, keys)
    loader = DataLoader(PanoImages(paths, image_size), batch_size, shuffle=False, num_workers=workers)
    encoder = encoder.to(device).eval()
    meta = {**meta, "image_size": list(image_size), "dim": encoder.dim,
            "view_order": "v = camera * 6 + yaw (camera 0 up, 1 horizontal, 2 down; .conf yaw 0..5)"}
    return write_pano_store(out, keys, pano_batches(encoder, loader, device, progress), angles,
                            "float16" if float16 else "float32", meta)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ckpt", default=None, help="detector checkpoint written by 'bsg train-det' (its image "
                        "backbone and data.image_size); optional with --timm and --image-size")
    parser.add_argument("--shards", required=True, help="build folder written by 'm3d2 build'")
    parser.add_argument("--scans", default=None, help="raw v1/scans folder (default: the one the build's manifest "
                        "names)")
    add_writer_arguments(parser, "viewpoints per backbone batch", "image-decoding worker processes")
    parser.add_argument("--timm", default=None, metavar="NAME", help="a timm model by name instead of the "
                        "detector's backbone (needs pip install '.[timm]')")
    parser.add_argument("--timm-pretrained", action="store_true", help="timm's pretrained weights (fetched by timm)")
    parser.add_argument("--image-size", type=int, nargs=2, default=None, metavar=("H", "W"),
                        help="resize the views to H x W (default: the checkpoint's data.image_size)")


def prepare(args: argparse.Namespace):
    """(encoder, image_size, reader, keys, device, meta) shared by extract-pano and extract-objects."""
    if args.batch_size < 1 or args.workers < 0:
        raise InputError(f"--batch-size {args.batch_size} / --workers {args.workers}: expected >= 1 / >= 0")
    device = resolve_device(args.device)
    encoder, image_size, backbone = build_image_encoder(args.ckpt, args.timm, args.timm_pretrained)
    if args.image_size is not None:
        image_size = tuple(args.image_size)
    if image_size is None or min(image_size) < 1:
        raise InputError("--image-size H W: needed (positive) when no --ckpt gives data.image_size")
    if args.scans is not None and not Path(args.scans).is_dir():
        raise InputError(f"--scans {args.scans}: not a folder (expected a Matterport3D v1/scans folder)")
    reader = open_reader(args.shards)
    if args.scans is not None:
        reader.scans_root = Path(args.scans)  # what ShardReader(root, scans_root) sets; the tables are read once
    keys = reader.keys(split=args.split)
    if not keys:
        raise InputError(f"--shards {args.shards}: no viewpoints" + (f" in split {args.split}" if args.split else ""))
    ckpt = provenance_path(args.ckpt, args.out) if args.ckpt else None
    meta = {"checkpoint": ckpt, "git": git_revision(), "backbone": backbone,
            "shards": Path(args.shards).name, "split": args.split}
    return encoder, image_size, reader, keys, device, meta


def run(args: argparse.Namespace) -> int:
    encoder, image_size, reader, keys, device, meta = prepare(args)
    info = extract_pano(encoder, reader.scans_root, keys, args.out, image_size=image_size, float16=args.float16,
                        batch_size=args.batch_size, workers=args.workers, device=device, meta=meta,
                        progress=not args.no_progress)
    per = info["bytes_per_viewpoint"] + PANO_VIEWS * 2 * 4
    print(f"wrote panoramic features of {len(keys)} viewpoints ({PANO_VIEWS} x {encoder.dim}, {per} B each with "
          f"the angles) to {args.out}")
    return 0
