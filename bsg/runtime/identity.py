"""What names a run or an input, in one place: file fingerprints and the config fields left out of keys.

A run's key is a hash of what it computes from (its config, the digests of its world and stores). Fields added to a
config after runs were recorded are left out of the key while they hold the value every earlier run had
(``*_KEY_NEUTRAL``), so recorded runs keep their keys and a table rebuilt from their records trains nothing; the
same tables fill such a field in where a saved config lacks it (``bsg.runtime.config.with_former``), so older runs
rebuild as trained.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

# the detector's (bsg.det.config: bsg.experiments.det_table.run_key, a store's identity, from_saved) and the navigator's
# (bsg.experiments.identity.key_inputs) fields added after runs were recorded, at their former value
DET_KEY_NEUTRAL = {"model": {"decoder_attention": "global", "decoder_points": 4, "decoder_image_attention": False}}
NAV_KEY_NEUTRAL = {"policy": {"fusion": "fixed"}, "model": {"pos_init_std": 1.0}}

_CHUNK = 1 << 20


def without_neutral(data: dict, neutral: dict) -> dict:
    """A config dict without the ``neutral`` fields (section -> field -> value) that hold their neutral value (a
    copy, sections copied one level deep; the input is not changed)."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for section, fields in neutral.items():
        if isinstance(out.get(section), dict):
            out[section] = {k: v for k, v in out[section].items() if fields.get(k, object()) != v}
    return out


def file_fingerprint(path: str | os.PathLike) -> str:
    """sha256 of a file's size, first and last MiB (the whole file when it is at most 2 MiB): cheap for a store of
    gigabytes, and a changed store is caught by its size, header or last rows."""
    path = Path(path)
    h = hashlib.sha256()
    size = path.stat().st_size
    h.update(str(size).encode())
    with open(path, "rb") as f:
        if size <= 2 * _CHUNK:
            h.update(f.read())
        else:
            h.update(f.read(_CHUNK))
            f.seek(size - _CHUNK)
            h.update(f.read(_CHUNK))
    return h.hexdigest()
