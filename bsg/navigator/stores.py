"""Opening the stores a navigator run reads (``--bev``, ``--pano``, ``--objects``)."""

from __future__ import annotations

from bsg.features import BevStore
from bsg.navigator.agent import Stores


def open_stores(bev: str | None, pano: str | None, objects: str | None) -> Stores:
    pano_store = obj_store = None
    if pano:
        from bsg.features.pano import open_pano_store

        pano_store = open_pano_store(pano)
    if objects:
        from bsg.features.objects import ObjectStore

        obj_store = ObjectStore(objects)
    return Stores(bev=BevStore(bev) if bev else None, pano=pano_store, objects=obj_store)
