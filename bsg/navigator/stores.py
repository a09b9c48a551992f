"""Opening the stores a navigator run reads (``--bev``, ``--pano``, ``--objects``)."""

from __future__ import annotations

import argparse

from bsg.features import BevStore
from bsg.navigator.agent import Stores

STORE_OPTIONS = ("bev", "pano", "objects")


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
