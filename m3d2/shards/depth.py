"""Depth entries of a ``--with-depth`` build: the source depth PNGs, checked and decoded to metres.

A depth entry is the unchanged bytes of a Matterport3D ``undistorted_depth_images/<pano>_d1_<k>.png``: a
single-channel 16-bit PNG of z-depth (along the camera's optical axis) in 0.25 mm units, 0 = no reading, the size
of the colour image of the same camera. They live in the ``depth`` table (:data:`m3d2.shards.schema.DEPTH`) and
on the MCAP topics ``/camera/i1_<k>/depth``.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from m3d2.errors import FormatError
from m3d2.io.images import DEPTH_UNITS_PER_METRE, PNG_GRAYSCALE, decode_depth_units, png_size


def check_depth_png(where: str | os.PathLike, data: bytes, size: tuple[int, int] | None = None) -> None:
    """FormatError naming ``where`` unless ``data`` is a structurally sound single-channel 16-bit PNG whose size is
    ``size`` = (width, height) when given. Only the chunks are parsed (:func:`m3d2.io.images.png_size`), nothing
    is decoded."""
    png_size(where, data, size)
    bit_depth, colour = struct.unpack(">BB", data[24:26])  # IHDR: after the signature, length, type, width, height
    if bit_depth != 16 or colour != PNG_GRAYSCALE:
        raise FormatError(where, None, "depth image", "a single-channel 16-bit PNG",
                          f"bit depth {bit_depth}, colour type {colour}")


def decode_depth_png(data: bytes, where: str | os.PathLike = "depth PNG") -> np.ndarray:
    """float32 (H, W) z-depth in metres of a depth PNG's bytes (PNG units / 4000, 0 = no reading); the same values
    as :func:`m3d2.io.images.read_depth` of the file. FormatError naming ``where`` when the bytes are not a
    decodable single-channel 16-bit PNG (:func:`m3d2.io.images.decode_depth_units`)."""
    return decode_depth_units(where, data).astype(np.float32) / np.float32(DEPTH_UNITS_PER_METRE)
