"""``m3d2 check PATH...``: parse raw Matterport3D / connectivity / R2R / REVERIE files with the strict readers.

Each file is recognised by its name; folders are searched recursively. Every malformed file gets one line
``path:line: field 'f': expected X, got 'y'`` and the exit code is 2 if any file is malformed.
"""

from __future__ import annotations

import fnmatch
import os
import sys
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from m3d2.errors import FormatError


def _readers() -> list[tuple[str, Callable]]:
    from m3d2.io import conf, connectivity, house, images, ply, tasks

    return [
        ("*.house", house.read_house),
        ("*.ply", ply.read_house_ply),
        ("*.conf", conf.read_conf),
        ("BBox/*.json", tasks.read_bbox_file),
        ("*_connectivity.json", connectivity.read_connectivity),
        ("scans.txt", connectivity.read_scans_txt),
        ("R2R_*.json", tasks.read_r2r),
        ("R4R_*.json", tasks.read_r2r),
        ("REVERIE_*.json", tasks.read_reverie),
        ("BBoxes.json", tasks.read_bboxes),
        ("*_i[0-2]_[0-5].jpg", _verify_color),
        ("*_d[0-2]_[0-5].png", images.read_depth),
    ]


def _verify_color(path: Path) -> None:
    """Decode a whole colour JPEG (truncated or undecodable images are errors)."""
    from m3d2.io.images import verify_jpeg
    from m3d2.io.text import read_bytes

    verify_jpeg(path, read_bytes(path, "colour image"))


def reader_for(path: Path, readers=None) -> Callable | None:
    """The strict reader of a file, chosen by its name (None: not a known raw file)."""
    for pattern, read in readers or _readers():
        name = f"{path.parent.name}/{path.name}" if "/" in pattern else path.name
        if fnmatch.fnmatchcase(name, pattern):
            return read
    return None


def check_paths(paths: list[str | os.PathLike], progress: bool = True) -> tuple[int, list[str]]:
    """Parse every known file under ``paths``. Returns (number of files checked, error lines)."""
    readers = _readers()
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(f for f in p.rglob("*") if f.is_file() and reader_for(f, readers))
        elif p.is_file() and reader_for(p, readers):
            files.append(p)
        elif p.exists():
            raise FormatError(p, None, "file name", "a known raw file (.house, .ply, .conf, *_connectivity.json, "
                              "R2R_*/R4R_*/REVERIE_*.json, BBoxes.json, BBox/*.json, scans.txt, images)", p.name)
        else:
            raise FormatError(p, None, "path", "an existing file or folder")
    errors = []
    for f in tqdm(files, desc="checking", unit="file", disable=not progress or len(files) < 50):
        try:
            reader_for(f, readers)(f)
        except FormatError as e:
            errors.append(str(e))
        except Exception as e:  # a reader bug must not hide the files after it: report it as this file's line
            errors.append(f"{f}: field 'file': expected a file the reader handles, got an internal error "
                          f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); please report it")
    return len(files), errors


def add_arguments(p) -> None:
    p.add_argument("paths", nargs="+", help="files or folders (a world folder, a v1/scans folder, a scan, ...)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    n, errors = check_paths(args.paths, progress=not args.quiet)
    for line in errors:
        print(line, file=sys.stderr)
    print(f"checked {n} files: {n - len(errors)} ok, {len(errors)} malformed")
    return 2 if errors else 0
