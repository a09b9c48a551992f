"""What a feature store is (its identity, without its bytes) and what it holds (its digest, with them)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from bsg.features.store import read_meta
from bsg.runtime.identity import file_fingerprint
from bsg.runtime.migrations import DETECTOR
from m3d2.errors import InputError

# meta.json fields that say where a store came from (the code revision, the paths of the checkpoint, shards,
# BBoxes.json or learned store (gt-bev --with) it read), not what it holds: left out of its digest, so the same
# features extracted at another commit or in another folder layout keep the keys of the runs that read them (their
# committed records resume a table on a fresh machine); what the features are is in the fingerprint of features.npy
# and the rest of meta.json.
PROVENANCE_FIELDS = ("git", "checkpoint", "shards", "bboxes", "store")


def store_description(store: str | os.PathLike) -> bytes:
    """A store folder's ``meta.json`` without the :data:`PROVENANCE_FIELDS` (and its detector config without the
    fields added later at their former value), as canonical JSON bytes."""
    store = Path(store)
    if not (store / "meta.json").is_file():
        raise InputError(f"{store}: not a store folder (no meta.json)")
    meta = read_meta(store)
    if isinstance(meta.get("config"), dict):  # the detector's config
        meta["config"] = DETECTOR.key_view(meta["config"])
    return json.dumps({k: v for k, v in meta.items() if k not in PROVENANCE_FIELDS}, sort_keys=True).encode()


def store_digest(path: str | os.PathLike) -> str:
    """A store folder: sha256 of its ``meta.json`` (the detector config, grid, views, ...) without the
    :data:`PROVENANCE_FIELDS`, and the fingerprint of ``features.npy``; a store file (a DUET ``.hdf5``): its
    fingerprint. Changed features change the fingerprint; a store extracted again from the same checkpoint, byte for
    byte the same features, keeps its digest wherever the checkpoint and the store lie."""
    path = Path(path)
    if path.is_file():
        return file_fingerprint(path)
    h = hashlib.sha256(store_description(path))
    h.update(file_fingerprint(path / "features.npy").encode())
    return h.hexdigest()


def store_identity(path: str | os.PathLike) -> str:
    """What a store is, without its bytes: sha256 of ``meta.json`` without the :data:`PROVENANCE_FIELDS` (its kind,
    shape and dtype, the detector config, grid, views, ...); a store file: its fingerprint. Two extractions with the
    same identity and other feature bytes (another CPU, another regenerated checkpoint of the same config) are the same
    experiment's input; ``bsg ablate --adopt`` relies on it."""
    path = Path(path)
    return file_fingerprint(path) if path.is_file() else hashlib.sha256(store_description(path)).hexdigest()
