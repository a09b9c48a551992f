"""What names an ablation run: the digests of its world and stores, its key, and the record beside it.

A navigator (or pretraining) run is ``DIR/runs/<key>`` (``DIR/pretrain/<key>``), ``key`` (:func:`nav_key`) the hash
of :func:`key_inputs`: the resolved config (``train.threads`` left out: it does not change what is computed; the
fields added later left out at their former value, :data:`bsg.runtime.migrations.NAVIGATOR`), the dataset, the
world's digest (:func:`world_digest`), the digest of every store it reads (:func:`store_digest`) and the key of the
pretraining run it starts from. Its ``ablate.json`` (:func:`run_record`) holds those inputs and what ``--adopt``
compares besides: the identities of the world (:func:`world_identity`) and of the stores (:func:`store_identity`),
equal across CPUs whose floating point differs in the last bits. The store identities and the config schemas live
below this package (:mod:`bsg.features.identity`, :mod:`bsg.runtime.migrations`), where the detector finds them too.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from bsg.features.identity import PROVENANCE_FIELDS, store_digest, store_identity
from bsg.nav.data import get_spec
from bsg.navigator.config import to_dict
from bsg.runtime.identity import file_fingerprint
from bsg.runtime.migrations import NAVIGATOR
from bsg.runtime.run import provenance_path

WORLD_DIGITS = 9  # significant digits of every number in world_identity
RECORD_EXTRA = ("store_paths", "store_identities", "world_identity", "grown_from")  # ablate.json beyond the inputs


def _world_files(root: Path, dataset: str) -> list[Path]:
    """The dataset's task files (``tasks/<PREFIX>_*.json``, ``BBoxes.json``) and the connectivity files."""
    prefix = get_spec(dataset).file_prefix
    files = sorted((root / "tasks").glob(f"{prefix}_*.json")) + sorted((root / "connectivity").glob("*.json"))
    if (root / "tasks" / "BBoxes.json").exists():
        files.append(root / "tasks" / "BBoxes.json")
    return files


def world_digest(data: str | os.PathLike, dataset: str) -> str:
    """sha256 over the dataset's task files (``tasks/<PREFIX>_*.json``, ``BBoxes.json``) and the connectivity files."""
    root = Path(data)
    h = hashlib.sha256()
    for p in _world_files(root, dataset):
        h.update(f"{p.relative_to(root).as_posix()}\0{file_fingerprint(p)}\0".encode())
    return h.hexdigest()


def world_identity(data: str | os.PathLike, dataset: str) -> str:
    """What :func:`world_digest` hashes, parsed, with every float rounded to :data:`WORLD_DIGITS` significant digits:
    the same world written on another CPU (measured: the benchmark world on an Intel Ice Lake Xeon has other task and
    connectivity bytes than on the AMD EPYCs, and the same forward baseline to every digit: last-bit differences of
    floating-point results between instruction sets) has the same identity. ``--adopt`` compares it."""

    def rounded(text: str) -> str:
        return f"{float(text):.{WORLD_DIGITS}g}"

    root = Path(data)
    h = hashlib.sha256()
    for p in _world_files(root, dataset):
        content = json.dumps(json.loads(p.read_text(), parse_float=rounded), sort_keys=True)
        h.update(f"{p.relative_to(root).as_posix()}\0{content}\0".encode())
    return h.hexdigest()


def key_inputs(cfg, dataset: str, world: str, stores: dict[str, str], init: str | None = None) -> dict:
    """What a navigator (or pretraining) run's key hashes (``train.threads`` left out: an execution setting; the
    fields added later left out at their old value); ``init`` the key of the pretraining run it starts
    from, when it does."""
    config = to_dict(cfg)
    config["train"] = {k: v for k, v in config["train"].items() if k != "threads"}
    config = NAVIGATOR.key_view(config)
    inputs = {"config": config, "dataset": dataset, "world": world, "stores": dict(sorted(stores.items()))}
    return inputs | ({"init": init} if init else {})


def nav_key(cfg, dataset: str, world: str, stores: dict[str, str], init: str | None = None) -> str:
    """16 hex digits naming the run of ``cfg`` on ``dataset`` of the world with digest ``world`` reading the stores
    with digests ``stores`` (name -> digest), started from the pretraining run with key ``init`` (if any)."""
    blob = json.dumps(key_inputs(cfg, dataset, world, stores, init), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_record(inputs: dict, stores: dict[str, str], folder: Path, world: str) -> dict:
    """A run's ``ablate.json``: what its key hashes (``inputs``), where the stores were (relative to the run), their
    identities (:func:`store_identity`) and the world's identity ``world`` (:func:`world_identity`): what ``--adopt``
    compares, not part of the key."""
    return {
        **inputs,
        "store_paths": {k: provenance_path(v, folder) for k, v in stores.items()},
        "store_identities": {k: store_identity(v) for k, v in stores.items()},
        "world_identity": world,
    }


def experiment(inputs: dict) -> str:
    """What ``--adopt`` compares between a run and a record: the key's inputs without the store digests (their kinds
    stay) and without the pretraining key (compared through the adopted pretraining runs)."""
    same = {k: inputs[k] for k in ("config", "dataset")}
    return json.dumps({**same, "stores": sorted(inputs["stores"]), "pretrained": "init" in inputs}, sort_keys=True)


class TableDigests:
    """The digests of one table's world and stores, each computed once; the world's identity (parsing every task
    file) only when asked for: what ``--adopt`` compares and each run records when it trains."""

    def __init__(self, data: str | os.PathLike, dataset: str):
        self.data, self.dataset = data, dataset
        self.world = world_digest(data, dataset)
        self._identity: str | None = None
        self._stores: dict[str, str] = {}

    def world_identity(self) -> str:
        if self._identity is None:
            self._identity = world_identity(self.data, self.dataset)
        return self._identity

    def store(self, path: str) -> str:
        if path not in self._stores:
            self._stores[path] = store_digest(path)
        return self._stores[path]

    def stores(self, paths: dict[str, str]) -> dict[str, str]:
        """name -> digest; a store not made yet keys by its path (a dry run's detector stores)."""
        return {k: (self.store(p) if Path(p).exists() else p) for k, p in paths.items()}


__all__ = [
    "PROVENANCE_FIELDS",
    "RECORD_EXTRA",
    "WORLD_DIGITS",
    "TableDigests",
    "experiment",
    "file_fingerprint",
    "key_inputs",
    "nav_key",
    "run_record",
    "store_digest",
    "store_identity",
    "world_digest",
    "world_identity",
]
