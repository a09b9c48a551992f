"""Matterport3D undistorted images: file names, 16-bit depth PNGs and colour JPEGs.

Names: ``<pano>_i<camera>_<yaw>.jpg`` (colour) and ``<pano>_d<camera>_<yaw>.png`` (depth), camera 0..2
(0 looks ~41 degrees up, 1 is horizontal, 2 looks ~42 degrees down), yaw 0..5 (60 degrees apart).
Depth PNGs hold z-depth (along the camera axis) in units of 0.25 mm (``DEPTH_UNITS_PER_METRE``); 0 means no
reading. Colour arrays are uint8 (H, W, 3) RGB with the origin at the top-left pixel.
"""

from __future__ import annotations

import collections
import io
import os
import re
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError  # header parsing and full JPEG verification

from m3d2.errors import FormatError, InputError
from m3d2.io.atomic import write_bytes_atomic

DEPTH_UNITS_PER_METRE = 4000
NUM_CAMERAS = 3
NUM_YAWS = 6
HORIZONTAL_CAMERA = 1

_NAME_RE = re.compile(r"(?P<pano>[^\s/\\]+)_(?P<kind>[id])(?P<camera>[0-9]+)_(?P<yaw>[0-9]+)\.(?P<ext>jpg|png)")
_EXTENSION = {"i": "jpg", "d": "png"}


def _image_name(pano: str, kind: str, camera: int, yaw: int) -> str:
    if not isinstance(pano, str) or not pano or any(c.isspace() or c in "/\\" for c in pano):
        raise InputError(f"panorama name: expected a non-empty str without whitespace or slashes, got {pano!r}")
    if not (isinstance(camera, (int, np.integer)) and 0 <= camera < NUM_CAMERAS):
        raise InputError(f"camera: expected an integer in 0..{NUM_CAMERAS - 1}, got {camera!r}")
    if not (isinstance(yaw, (int, np.integer)) and 0 <= yaw < NUM_YAWS):
        raise InputError(f"yaw: expected an integer in 0..{NUM_YAWS - 1}, got {yaw!r}")
    return f"{pano}_{kind}{int(camera)}_{int(yaw)}.{_EXTENSION[kind]}"


def color_image_name(pano: str, camera: int, yaw: int) -> str:
    """``<pano>_i<camera>_<yaw>.jpg``."""
    return _image_name(pano, "i", camera, yaw)


def depth_image_name(pano: str, camera: int, yaw: int) -> str:
    """``<pano>_d<camera>_<yaw>.png``."""
    return _image_name(pano, "d", camera, yaw)


def parse_image_name(name: str | os.PathLike) -> tuple[str, str, int, int]:
    """``(pano, kind, camera, yaw)`` of an image file name (a path: its last component); ``kind`` is 'i'
    (colour, .jpg) or 'd' (depth, .png). FormatError when the name does not follow the pattern."""
    base = Path(name).name
    m = _NAME_RE.fullmatch(base)
    if (
        not m
        or _EXTENSION[m["kind"]] != m["ext"]
        or int(m["camera"]) >= NUM_CAMERAS
        or int(m["yaw"]) >= NUM_YAWS
        or len(m["camera"]) > 1
        or len(m["yaw"]) > 1
    ):
        raise FormatError(name, None, "image name", "'<pano>_i<0..2>_<0..5>.jpg' or '<pano>_d<0..2>_<0..5>.png'", base)
    return m["pano"], m["kind"], int(m["camera"]), int(m["yaw"])


def _read_bytes(path) -> np.ndarray:
    try:
        return np.fromfile(path, dtype=np.uint8)
    except FileNotFoundError as e:
        raise FormatError(path, None, "file", "an existing image file", "missing") from e
    except IsADirectoryError as e:
        raise FormatError(path, None, "file", "an image file", "a directory") from e


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# zlib's deflate cannot expand data by more than about 1032:1, so a PNG whose IDAT chunks hold fewer than
# (raw bytes / 1032) bytes cannot decode to the size its IHDR claims: it is rejected before any allocation.
_DEFLATE_MAX_RATIO = 1032
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}  # colour type -> samples per pixel


def png_size(path: str | os.PathLike, data: bytes, size: tuple[int, int] | None = None) -> tuple[int, int]:
    """``(width, height)`` of a PNG after checking its chunk structure against the file, without decoding.

    Every chunk length must fit in the file, the first chunk must be a 13-byte IHDR with positive dimensions,
    the IDAT bytes must be able to inflate to the raw size the IHDR claims, and (when given) the size must equal
    ``size`` = (width, height), e.g. from the ``.house`` I line. FormatError otherwise.
    """
    if data[:8] != PNG_SIGNATURE:
        raise FormatError(path, None, "depth image", "a PNG file", data[:8])
    pos, n, header, idat = 8, len(data), None, 0
    while pos < n:
        if pos + 8 > n:
            raise FormatError(path, None, "PNG chunk", f"a chunk header at byte {pos}", "end of file")
        length, kind = struct.unpack(">I4s", data[pos : pos + 8])
        if length > n - pos - 12:
            raise FormatError(
                path,
                None,
                f"PNG chunk {kind.decode('latin-1')!r} length",
                f"at most the {max(n - pos - 12, 0)} bytes left in the file",
                length,
            )
        body = data[pos + 8 : pos + 8 + length]
        if header is None:
            if kind != b"IHDR" or length != 13:
                raise FormatError(path, None, "PNG IHDR", "a 13-byte IHDR chunk first", kind.decode("latin-1"))
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += length
        elif kind == b"IEND":
            break
        pos += 12 + length
    if header is None:
        raise FormatError(path, None, "PNG IHDR", "a 13-byte IHDR chunk first", "none")
    width, height, depth, colour = header[:4]
    if not (0 < width < 1 << 31 and 0 < height < 1 << 31):
        raise FormatError(path, None, "PNG IHDR size", "a positive width and height", f"{width}x{height}")
    row = (width * _PNG_CHANNELS.get(colour, 4) * max(depth, 1) + 7) // 8 + 1
    if height * row > _DEFLATE_MAX_RATIO * idat + 1024:
        raise FormatError(
            path, None, "PNG IDAT", f"enough compressed data for {width}x{height} pixels", f"{idat} bytes"
        )
    if size is not None and (width, height) != tuple(size):
        raise FormatError(path, None, "image size", f"{size[0]}x{size[1]} (the .house I line)", f"{width}x{height}")
    return width, height


PNG_GRAYSCALE = 0  # IHDR colour type of a single-channel PNG


def decode_depth_units(path: str | os.PathLike, data: bytes, size: tuple[int, int] | None = None) -> np.ndarray:
    """uint16 (H, W) depth units of the bytes of a single-channel 16-bit PNG: FormatError naming ``path`` when the
    chunk structure or the size is wrong (:func:`png_size`; ``size`` = expected (width, height)), it is another
    kind of PNG, a chunk fails its CRC or the pixel data does not decode. Pillow decodes it (the same values as
    OpenCV's libpng, as fast) because libpng under OpenCV also prints an error line of its own on stderr."""
    width, height = png_size(path, data, size)
    if width * height > MAX_IMAGE_PIXELS:
        raise FormatError(path, None, "depth image", f"at most {MAX_IMAGE_PIXELS} pixels", f"{width}x{height}")
    bit_depth, colour = data[24], data[25]  # IHDR: after the signature, chunk length and type, width, height
    if (bit_depth, colour) != (16, PNG_GRAYSCALE):
        raise FormatError(path, None, "depth image", "a single-channel 16-bit PNG",
                          f"bit depth {bit_depth}, colour type {colour}")
    pos = 8
    while pos + 12 <= len(data):  # Pillow skips the IDAT CRCs that libpng checks
        length, kind = struct.unpack(">I4s", data[pos : pos + 8])
        end = pos + 8 + length
        if zlib.crc32(data[pos + 4 : end]) != struct.unpack(">I", data[end : end + 4])[0]:
            raise FormatError(path, None, f"PNG chunk {kind.decode('latin-1')!r}", "a matching CRC", "another")
        if kind == b"IEND":
            break
        pos = end + 4
    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
            units = np.asarray(im)  # mode I;16 (Pillow < 10: I, int32 holding the same 16-bit values)
    except Exception as e:  # Pillow raises OSError, SyntaxError, ValueError, zlib.error, ... for corrupt data
        raise FormatError(path, None, "depth image", "a decodable PNG", f"{type(e).__name__}: {e}") from e
    return units.astype(np.uint16, copy=False)


def read_depth(path: str | os.PathLike, size: tuple[int, int] | None = None) -> np.ndarray:
    """float32 (H, W) z-depth in metres from a 16-bit PNG; 0 = no reading. The chunk structure and the claimed
    size are checked before decoding (:func:`decode_depth_units`; ``size`` = expected (width, height))."""
    units = decode_depth_units(path, _read_bytes(path).tobytes(), size)
    return units.astype(np.float32) / np.float32(DEPTH_UNITS_PER_METRE)


def depth_to_units(depth_m) -> np.ndarray:
    """uint16 (H, W) depth units of a (H, W) depth in metres: rounded to the nearest 0.25 mm, 0 for non-finite
    or non-positive depths (and depths below 0.125 mm), clipped at 65535 (16.38 m)."""
    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.ndim != 2:
        raise InputError(f"depth: expected a (H, W) array in metres, got shape {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0)
    units = np.rint(np.where(valid, depth, 0.0) * DEPTH_UNITS_PER_METRE)
    return np.clip(units, 0, np.iinfo(np.uint16).max).astype(np.uint16)


def encode_depth(depth_m) -> bytes:
    """16-bit PNG bytes of a (H, W) depth in metres (see :func:`depth_to_units`)."""
    ok, png = cv2.imencode(".png", depth_to_units(depth_m))
    if not ok:
        raise InputError("encode_depth: OpenCV could not encode a PNG")
    return png.tobytes()


def write_depth(path: str | os.PathLike, depth_m) -> None:
    """Write a (H, W) depth in metres as a 16-bit PNG (see :func:`depth_to_units`), atomically."""
    write_bytes_atomic(path, encode_depth(depth_m))


# No Matterport image is near this; a header claiming more is rejected before decoding (Pillow's own bomb limit).
MAX_IMAGE_PIXELS = 1 << 27


def image_header(path: str | os.PathLike, data: bytes) -> tuple[str, tuple[int, int]]:
    """``(format, (width, height))`` from the header only (Pillow parses the header lazily; nothing is decoded)."""
    try:
        with Image.open(io.BytesIO(data)) as im:
            return im.format, tuple(im.size)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, struct.error, zlib.error) as e:
        raise FormatError(path, None, "colour image", "a readable image header", "unreadable data") from e
    except Image.DecompressionBombError as e:
        raise FormatError(path, None, "colour image", f"at most {MAX_IMAGE_PIXELS} pixels", "more") from e


def verify_jpeg(path: str | os.PathLike, data: bytes, size: tuple[int, int] | None = None) -> tuple[int, int]:
    """Decode a whole JPEG (about 20 ms for 1280x1024): FormatError when it is not a JPEG, its size is not
    ``size`` = (width, height), it is truncated (no end-of-image marker, or the entropy data stops early) or it
    does not decode. Corruption that still decodes to some pixels cannot be told from a real image."""
    fmt, got = image_header(path, data)
    if fmt != "JPEG":
        raise FormatError(path, None, "colour image", "a JPEG file", fmt)
    if size is not None and got != tuple(size):
        raise FormatError(path, None, "image size", f"{size[0]}x{size[1]} (the .house I line)", f"{got[0]}x{got[1]}")
    if got[0] * got[1] > MAX_IMAGE_PIXELS:
        raise FormatError(path, None, "colour image", f"at most {MAX_IMAGE_PIXELS} pixels", f"{got[0]}x{got[1]}")
    if data.rstrip(b"\0")[-2:] != b"\xff\xd9":
        raise FormatError(path, None, "colour image", "a complete JPEG (end-of-image marker)", "truncated data")
    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
    except Exception as e:  # Pillow raises OSError, SyntaxError, ValueError, ... for corrupt entropy data
        raise FormatError(path, None, "colour image", "a JPEG that decodes", f"{type(e).__name__}: {e}") from e
    return got


def read_color(path: str | os.PathLike) -> np.ndarray:
    """uint8 (H, W, 3) RGB of an image file (JPEG or anything OpenCV decodes); EXIF orientation is ignored.
    The header's size is checked against :data:`MAX_IMAGE_PIXELS` before decoding."""
    data = _read_bytes(path)
    if data.size:
        _, (w, h) = image_header(path, data.tobytes())
        if w * h > MAX_IMAGE_PIXELS:
            raise FormatError(path, None, "colour image", f"at most {MAX_IMAGE_PIXELS} pixels", f"{w}x{h}")
    try:
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION) if data.size else None
    except cv2.error:
        bgr = None
    if bgr is None:
        raise FormatError(path, None, "colour image", "a decodable image", "corrupt data")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def encode_jpeg(rgb, quality: int = 90) -> bytes:
    """JPEG bytes of a uint8 (H, W, 3) RGB array (OpenCV/libjpeg: same input and quality => same bytes)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"encode_jpeg: expected a uint8 (H, W, 3) RGB array, got {rgb.dtype} {rgb.shape}")
    if not (isinstance(quality, (int, np.integer)) and 0 <= quality <= 100):
        raise InputError(f"encode_jpeg: quality must be an integer in 0..100, got {quality!r}")
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    ok, jpg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise InputError("encode_jpeg: OpenCV could not encode a JPEG")
    return jpg.tobytes()


def write_color(path: str | os.PathLike, rgb, quality: int = 90) -> None:
    """Write a uint8 (H, W, 3) RGB array as a JPEG, atomically."""
    write_bytes_atomic(path, encode_jpeg(rgb, quality))


def write_view(color_path: str | os.PathLike, rgb, depth_path: str | os.PathLike, depth_m, quality: int = 90) -> None:
    """Write one camera's colour JPEG and depth PNG (:func:`write_color`, :func:`write_depth`)."""
    write_color(color_path, rgb, quality)
    write_depth(depth_path, depth_m)


class ImageWriter:
    """Encodes and writes colour JPEGs and depth PNGs on a background thread while the caller renders the next
    view (OpenCV's encoders and numpy release the GIL). Each file is written by :func:`write_color` or
    :func:`write_depth`: the same bytes, atomically. The arrays handed over must not change afterwards.

    At most ``max_pending_bytes`` of images wait (at least one call's); :meth:`close` (or leaving a ``with``
    block) waits for all of them and raises the first error; a call may raise the error of an earlier one.
    ``threads=0`` writes synchronously.
    """

    def __init__(self, threads: int = 1, max_pending_bytes: int = 64 << 20):
        self._pool = ThreadPoolExecutor(threads, thread_name_prefix="image-writer") if threads > 0 else None
        self._pending: collections.deque = collections.deque()  # (future, bytes)
        self._pending_bytes = 0
        self._max_pending_bytes = max_pending_bytes

    def _submit(self, size: int, fn, *args) -> None:
        if self._pool is None:
            fn(*args)
            return
        while self._pending and (self._pending[0][0].done() or self._pending_bytes + size > self._max_pending_bytes):
            self._wait_oldest()  # finished writes leave the queue (raising their error) as soon as possible
        self._pending.append((self._pool.submit(fn, *args), size))
        self._pending_bytes += size

    def _wait_oldest(self) -> None:
        future, size = self._pending.popleft()
        self._pending_bytes -= size
        future.result()

    def color(self, path: str | os.PathLike, rgb, quality: int = 90) -> None:
        """Queue :func:`write_color`."""
        self._submit(np.asarray(rgb).nbytes, write_color, path, rgb, quality)

    def depth(self, path: str | os.PathLike, depth_m) -> None:
        """Queue :func:`write_depth`."""
        self._submit(np.asarray(depth_m).nbytes, write_depth, path, depth_m)

    def view(self, color_path: str | os.PathLike, rgb, depth_path: str | os.PathLike, depth_m, quality: int = 90):
        """Queue :func:`write_view` (one task for both images of a camera)."""
        size = np.asarray(rgb).nbytes + np.asarray(depth_m).nbytes
        self._submit(size, write_view, color_path, rgb, depth_path, depth_m, quality)

    def close(self) -> None:
        """Wait for every queued image; raises the first error."""
        try:
            while self._pending:
                self._wait_oldest()
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ImageWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        elif self._pool is not None:  # an error in the caller: drop what has not started, keep its exception
            self._pool.shutdown(wait=True, cancel_futures=True)
