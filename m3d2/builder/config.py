"""The build configuration: what determines the content of a build (recorded in the manifest) and how it runs."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from m3d2.builder.boxes import BOX_SOURCES
from m3d2.errors import InputError

EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class BuildConfig:
    """Everything the output bytes depend on besides the input files.

    ``scans`` is the ``v1/scans`` folder (absolute while building; the manifest stores the folders relative to
    the build folder, see :meth:`relative_to` / :meth:`resolved`, so a build moves with its world);
    ``connectivity`` the folder of ``<scan>_connectivity.json`` files or None (viewpoints = all .house
    panoramas); ``splits`` the folder of ``<split>.txt`` lists or None (the official lists shipped in
    ``annotations/splits``). ``max_distance`` (metres, None = unlimited) drops boxes whose centre is farther from
    the panorama centre. Objects with fewer than ``min_vertices`` distinct vertices or an extent below
    ``min_extent`` metres get no box. ``with_depth`` also passes each camera's depth PNG through into the
    ``depth`` table and the MCAP (see :mod:`m3d2.shards.depth`); the manifest records it only when it is on, so a
    build without it has the bytes it had before the option existed.
    """

    scans: str
    connectivity: str | None = None
    splits: str | None = None
    box_source: str = "pca"
    max_distance: float | None = None
    min_vertices: int = 4
    min_extent: float = 0.01
    with_depth: bool = False

    def __post_init__(self):
        if self.box_source not in BOX_SOURCES:
            raise InputError(f"--box-source: expected one of {', '.join(BOX_SOURCES)}, got {self.box_source!r}")
        if self.max_distance is not None and not (math.isfinite(self.max_distance) and self.max_distance > 0):
            raise InputError(f"--max-distance: expected a positive number of metres, got {self.max_distance}")
        if self.min_vertices < 3:
            raise InputError(f"--min-vertices: expected at least 3, got {self.min_vertices}")
        if not (math.isfinite(self.min_extent) and self.min_extent >= 0):
            raise InputError(f"--min-extent: expected a number of metres >= 0, got {self.min_extent}")
        if not isinstance(self.with_depth, bool):
            raise InputError(f"--with-depth: expected true or false, got {self.with_depth!r}")

    def to_dict(self) -> dict:
        """The fields as the manifest stores them; ``with_depth`` only when on (older builds have no such key)."""
        data = asdict(self)
        if not self.with_depth:
            del data["with_depth"]
        return data

    def relative_to(self, out: str | os.PathLike) -> BuildConfig:
        """The config as the manifest of the build folder ``out`` stores it: the folders relative to ``out``
        (POSIX separators), so that moving a world together with its build keeps the paths right."""
        def rel(folder: str | None) -> str | None:
            return None if folder is None else Path(os.path.relpath(folder, out)).as_posix()
        return replace(self, scans=rel(self.scans), connectivity=rel(self.connectivity), splits=rel(self.splits))

    def resolved(self, out: str | os.PathLike) -> BuildConfig:
        """The inverse of :meth:`relative_to`: folders made absolute against the build folder ``out`` (absolute
        folders, as older manifests hold, are kept)."""
        def absolute(folder: str | None) -> str | None:
            return None if folder is None else os.path.normpath(Path(out).resolve() / folder)
        return replace(self, scans=absolute(self.scans), connectivity=absolute(self.connectivity),
                       splits=absolute(self.splits))

    @classmethod
    def from_dict(cls, data: dict) -> BuildConfig:
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise InputError(f"build config: unknown keys {', '.join(sorted(unknown))}")
        return cls(**data)


@dataclass(frozen=True)
class RunOptions:
    """How a build runs (not part of its content): output folder, scan selection, parallelism, progress, and
    whether every JPEG (and depth PNG of a ``with_depth`` build) is decoded (``verify_images``; otherwise only
    headers are read)."""

    out: str
    scan_ids: tuple[str, ...] | None = None
    workers: int = 1
    executor: str = "local"
    overwrite: bool = False
    progress: bool = True
    verify_images: bool = False

    def __post_init__(self):
        if self.workers < 1:
            raise InputError(f"--workers: expected at least 1, got {self.workers}")
        if self.executor not in EXECUTORS:
            raise InputError(f"--executor: expected one of {', '.join(EXECUTORS)}, got {self.executor!r}")


def _default_folder(scans: Path, name: str) -> Path | None:
    """``<scans>/../../<name>`` (the world layout next to ``v1/scans``) when it exists."""
    folder = scans.parent.parent / name
    return folder if folder.is_dir() else None


def build_config(args) -> tuple[BuildConfig, RunOptions]:
    """Resolve the ``m3d2 build`` arguments: folders made absolute, the connectivity and splits defaults found
    next to ``--scans``; every folder named must exist (InputError otherwise)."""
    scans = Path(args.scans).resolve()
    if not scans.is_dir():
        raise InputError(f"--scans {args.scans}: not a folder (expected a Matterport3D v1/scans folder)")
    folders = {}
    for name in ("connectivity", "splits"):
        given = getattr(args, name)
        if given is not None:
            folder = Path(given).resolve()
            if not folder.is_dir():
                raise InputError(f"--{name} {given}: not a folder")
        else:
            folder = _default_folder(scans, name)
        folders[name] = str(folder) if folder is not None else None
    cfg = BuildConfig(scans=str(scans), connectivity=folders["connectivity"], splits=folders["splits"],
                      box_source=args.box_source, max_distance=args.max_distance, min_vertices=args.min_vertices,
                      min_extent=args.min_extent, with_depth=getattr(args, "with_depth", False))
    run = RunOptions(out=str(Path(args.out).resolve()), scan_ids=tuple(args.scan_ids) if args.scan_ids else None,
                     workers=args.workers, executor=args.executor, overwrite=args.overwrite,
                     progress=not args.quiet, verify_images=getattr(args, "verify_images", False))
    return cfg, run
