"""Opening the stores a navigator run reads (``--bev``, ``--pano``, ``--objects``), and checking them against the
checkpoint a run continues, starts from or evaluates.

A checkpoint of ``bsg train-nav`` / ``bsg pretrain`` records the :func:`store_signature` of the stores it was
trained on (checkpoints written before that record the feature widths and the cell count, ``dims``):
:func:`match_checkpoint` compares it with the stores given now, before any work, so that a store of another
detector, width, view count or grid is one line naming the option, the field and both values, not a shape error
deep inside the model.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from bsg.features import BevStore, DuetPanoStore
from bsg.navigator.agent import Stores
from m3d2.errors import InputError

STORE_OPTIONS = ("bev", "pano", "objects")
FIELD_ORDER = ("width", "cells", "grid", "views", "kind")  # the first that differs is reported: sizes first
MAKES = {  # the command that writes a matching store, by option
    "bev": "'bsg extract-bev --ckpt DETECTOR' with the run's detector (or 'bsg gt-bev' for a ground-truth run)",
    "pano": "'bsg extract-pano' with the run's backbone, or a DUET .hdf5 of that width",
    "objects": "'bsg extract-objects' with the run's backbone",
}


def add_store_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bev", help="BEV store folder ('bsg extract-bev'); needed by the BSG branch")
    parser.add_argument("--pano", help="panoramic store folder ('bsg extract-pano') or a DUET .hdf5 file")
    parser.add_argument("--objects", help="object store folder ('bsg extract-objects'; REVERIE grounding)")


def store_paths(args: argparse.Namespace) -> dict[str, str]:
    """The store options given on the command line, by name (what a run records)."""
    return {k: getattr(args, k) for k in STORE_OPTIONS if getattr(args, k)}


def open_stores(bev: str | None, pano: str | None, objects: str | None) -> Stores:
    pano_store = obj_store = None
    if pano:
        from bsg.features.pano import open_pano_store

        pano_store = open_pano_store(pano)
    if objects:
        from bsg.features.objects import ObjectStore

        obj_store = ObjectStore(objects)
    return Stores(bev=BevStore(bev) if bev else None, pano=pano_store, objects=obj_store)


def _first_shape(store) -> tuple[int, ...]:
    shape = getattr(store, "feature_shape", None)
    if shape is None:  # an in-memory store of the tests: the shape of its first entry
        shape = np.shape(store.get(*next(iter(store.keys()))))
    return tuple(int(x) for x in shape)


def store_signature(stores: Stores) -> dict[str, dict]:
    """What a network trained on ``stores`` depends on, per store: ``kind``, feature ``width``, and ``cells`` /
    ``grid`` (BEV) or ``views`` (panorama). Plain JSON values; recorded in every navigator checkpoint."""
    sig = {}
    if stores.bev is not None:
        bev = {"kind": "bev", "width": _first_shape(stores.bev)[-1],
               "cells": int(np.asarray(stores.bev.cell_centres).shape[0])}
        grid = getattr(stores.bev, "meta", {}).get("grid")
        if isinstance(grid, dict) and {"bev_h", "bev_w"} <= set(grid):
            bev["grid"] = [int(grid["bev_h"]), int(grid["bev_w"])]
        sig["bev"] = bev
    if stores.pano is not None:
        views, width = _first_shape(stores.pano)[:2]
        kind = "duet" if isinstance(stores.pano, DuetPanoStore) else "pano"
        sig["pano"] = {"kind": kind, "width": width, "views": views}
    if stores.objects is not None:
        sig["objects"] = {"kind": "objects", "width": _first_shape(stores.objects)[-1]}
    return sig


def recorded_signature(ckpt: dict) -> dict[str, dict]:
    """The store signature a checkpoint records; for checkpoints older than it, what its ``dims`` tell."""
    if isinstance(ckpt.get("stores"), dict):
        return ckpt["stores"]
    dims = ckpt.get("dims", {})
    sig = {name: {"width": int(dims[name])} for name in STORE_OPTIONS if dims.get(name)}
    if "bev" in sig and "cells" in dims:
        sig["bev"]["cells"] = int(dims["cells"])
    return sig


def trained_store_paths(ckpt_path: str | os.PathLike) -> dict[str, str]:
    """The store paths a run's ``run.json`` records (beside its checkpoint), resolved from the run folder."""
    run = Path(ckpt_path).parent / "run.json"
    try:
        recorded = json.loads(run.read_text()).get("stores") or {}
    except (OSError, ValueError, AttributeError):
        return {}
    if not isinstance(recorded, dict):
        return {}
    return {k: os.path.normpath(run.parent / v) for k, v in recorded.items() if isinstance(v, str)}


def match_checkpoint(stores: Stores, ckpt: dict, source: str, ckpt_path: str | os.PathLike | None = None) -> None:
    """InputError unless every store given now matches the checkpoint's record of it (kind, width, views, cells,
    grid); ``source`` names the checkpoint in the message (e.g. ``--ckpt RUN/best.pt``). Stores the checkpoint
    was not trained on, and recorded stores not given now, are not compared (:func:`check_stores` says which a
    policy needs)."""
    found = store_signature(stores)
    trained = trained_store_paths(ckpt_path) if ckpt_path is not None else {}
    for name, record in recorded_signature(ckpt).items():
        for field in sorted(record, key=lambda f: FIELD_ORDER.index(f) if f in FIELD_ORDER else len(FIELD_ORDER)):
            expected, value = record[field], found.get(name, {}).get(field)
            if value is None or value == expected:
                continue
            store = getattr(stores, name)
            where = getattr(store, "root", None) or getattr(store, "path", None) or "the store"
            was = f" ({trained[name]})" if name in trained else ""
            raise InputError(
                f"--{name} {where}: {field} {_text(value)}, but {source} was trained on a store{was} with {field} "
                f"{_text(expected)}; make a matching store with {MAKES[name]}"
            )


def _text(value) -> str:
    return "x".join(map(str, value)) if isinstance(value, list) else str(value)
