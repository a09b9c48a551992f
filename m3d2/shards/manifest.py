"""``OUT/manifest.json``: tool version, build config, per-scan status, inputs, outputs, counts and skips.

Layout (keys sorted, no timestamps, so equal builds give equal bytes)::

    {"format": "m3d2-build/1", "tool": "m3d2 build", "version": "0.1.0",
     "config": {m3d2.builder.config.BuildConfig fields}, "complete": true,
     "scans": {"<scan>": {"status": "ok", "split": "train",
                          "inputs": {"house" | "ply" | "conf" | "connectivity": {"path", "bytes", "sha256"},
                                     "images": {"count", "bytes", "sha256"}},
                          "outputs": {"viewpoints" | "cameras" | "boxes" | "objects" | "mcap": {"path", ...}},
                          "counts": {"viewpoints", "viewpoints_with_boxes", "boxes", "objects", "boxes_per_class"},
                          "skipped": {reason: n}, "non_target": {mpcat40 name: n}}
               | {"status": "failed", "split": ..., "reason": "one line"}},
     "totals": {"scans_ok", "scans_failed", "viewpoints", "viewpoints_with_boxes", "boxes", "objects",
                "skipped": {...}, "non_target": {...}}}

A ``--with-depth`` build has ``"with_depth": true`` in its config (other builds have no such key), a
``"depth_images"`` input record (like ``images``, over the depth PNGs of its depth table) and a ``"depth"`` output.
``complete`` is true when every scan listed is ok. Paths are relative: the config's ``scans``, ``connectivity``
and ``splits`` folders to the build folder (so a world moved together with its build still resolves; readers
take the scans folder as an option when only the build moved, see :func:`scans_folder`), inputs to the
``--scans`` folder (the connectivity file to its folder), outputs to the build folder.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

from m3d2 import __version__
from m3d2.errors import FormatError
from m3d2.io.atomic import write_text_atomic
from m3d2.shards.schema import MANIFEST

FORMAT = "m3d2-build/1"
COUNT_KEYS = ("viewpoints", "viewpoints_with_boxes", "boxes", "objects")


def totals(scans: dict[str, dict]) -> dict:
    """Sums of the counts and skips of the ok scans, and the number of ok and failed scans."""
    ok = [e for e in scans.values() if e["status"] == "ok"]
    skipped, non_target = Counter(), Counter()
    for e in ok:
        skipped.update(e["skipped"])
        non_target.update(e["non_target"])
    out = {"scans_ok": len(ok), "scans_failed": len(scans) - len(ok)}
    out.update({k: sum(e["counts"][k] for e in ok) for k in COUNT_KEYS})
    out["skipped"] = dict(sorted(skipped.items()))
    out["non_target"] = dict(sorted(non_target.items()))
    return out


def manifest_dict(config: dict, scans: dict[str, dict]) -> dict:
    """The manifest of a build made with ``config`` (the BuildConfig fields) holding ``scans`` entries."""
    entries = {s: scans[s] for s in sorted(scans)}
    return {
        "format": FORMAT,
        "tool": "m3d2 build",
        "version": __version__,
        "config": dict(config),
        "complete": all(e["status"] == "ok" for e in entries.values()),
        "scans": entries,
        "totals": totals(entries),
    }


def write_manifest(out: str | os.PathLike, config: dict, scans: dict[str, dict]) -> dict:
    """Write the manifest atomically; returns what was written."""
    data = manifest_dict(config, scans)
    write_text_atomic(Path(out) / MANIFEST, json.dumps(data, indent=1, sort_keys=True) + "\n")
    return data


def scans_folder(root: str | os.PathLike, manifest: dict) -> Path:
    """The source ``--scans`` folder of the build in ``root``: the manifest's ``config.scans`` resolved against
    the build folder (older manifests hold an absolute path, which is kept)."""
    return Path(os.path.normpath(Path(root).resolve() / manifest["config"]["scans"]))


def read_manifest(root: str | os.PathLike) -> dict:
    """The manifest of a build folder; FormatError when missing or not a build manifest."""
    path = Path(root) / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise FormatError(path, None, "file", "a build manifest (run 'm3d2 build' first)", "missing") from e
    except json.JSONDecodeError as e:
        raise FormatError(path, e.lineno, "json", "valid JSON", e.msg) from e
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise FormatError(path, None, "format", repr(FORMAT), got)
    for key in ("config", "scans"):
        if not isinstance(data.get(key), dict):
            raise FormatError(path, None, key, "an object", data.get(key))
    return data
