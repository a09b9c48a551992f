"""The versioned data the toolkit ships in ``annotations/``: the 17 classes and the scan splits."""

from __future__ import annotations

import csv
import functools
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from m3d2.errors import FormatError

SPLITS = ("train", "val_unseen", "test")


def annotations_dir() -> Path:
    """The ``annotations/`` folder: ``M3D2_ANNOTATIONS`` when set, else the copy an installed wheel carries
    (``m3d2/_annotations``, mapped from the top-level folder at build time, see setup.py), else the top-level
    ``annotations/`` of a source checkout (editable installs)."""
    env = os.environ.get("M3D2_ANNOTATIONS")
    if env:
        return Path(env)
    packaged = resources.files("m3d2") / "_annotations"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[1] / "annotations"


@dataclass(frozen=True)
class ClassInfo:
    """One Matterport3D^2 class: ``class_id`` 0..16, table name, paper name, mpcat40 index, RGB colour."""

    class_id: int
    name: str
    paper_name: str
    mpcat40_index: int
    color: tuple[int, int, int]

    @property
    def color_hex(self) -> str:
        return "#%02x%02x%02x" % self.color


@functools.lru_cache(maxsize=4)
def load_classes(path: str | None = None) -> tuple[ClassInfo, ...]:
    """Read ``annotations/classes.csv``; rows are validated and returned ordered by ``class_id``."""
    path = Path(path) if path else annotations_dir() / "classes.csv"
    out = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        expected = ["class_id", "name", "paper_name", "mpcat40_index", "color"]
        if reader.fieldnames != expected:
            raise FormatError(path, 1, "header", ",".join(expected), ",".join(reader.fieldnames or []))
        for lineno, row in enumerate(reader, start=2):
            try:
                cid, mp = int(row["class_id"]), int(row["mpcat40_index"])
            except ValueError as e:
                raise FormatError(path, lineno, "class_id/mpcat40_index", "integers", row) from e
            color = row["color"]
            if len(color) != 7 or color[0] != "#":
                raise FormatError(path, lineno, "color", "#rrggbb", color)
            rgb = tuple(int(color[i : i + 2], 16) for i in (1, 3, 5))
            if cid != len(out):
                raise FormatError(path, lineno, "class_id", f"{len(out)} (consecutive from 0)", cid)
            out.append(ClassInfo(cid, row["name"], row["paper_name"], mp, rgb))
    return tuple(out)


def class_names() -> tuple[str, ...]:
    return tuple(c.name for c in load_classes())


def class_by_name() -> dict[str, ClassInfo]:
    return {c.name: c for c in load_classes()}


def class_by_mpcat40() -> dict[int, ClassInfo]:
    """Map an mpcat40 index to its class; indices not in the table (wall, floor, misc, ...) are absent."""
    return {c.mpcat40_index: c for c in load_classes()}


@functools.lru_cache(maxsize=4)
def load_scan_splits(folder: str | None = None) -> dict[str, str]:
    """Map scan id -> split from ``<folder>/<split>.txt`` (default: the official lists in annotations/).

    Each file lists one scan id per line; a scan listed in two splits is an error.
    """
    folder = Path(folder) if folder else annotations_dir() / "splits"
    out: dict[str, str] = {}
    found = False
    for split in SPLITS:
        path = folder / f"{split}.txt"
        if not path.exists():
            continue
        found = True
        for lineno, line in enumerate(path.read_text().splitlines(), start=1):
            scan = line.strip()
            if not scan:
                continue
            if scan in out and out[scan] != split:
                raise FormatError(path, lineno, "scan", f"a scan in one split only (already in {out[scan]})", scan)
            out[scan] = split
    if not found:
        raise FormatError(folder, None, "splits", f"one of {', '.join(s + '.txt' for s in SPLITS)}")
    return out
