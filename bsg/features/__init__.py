"""Per-viewpoint feature stores the navigator reads: the protocol, the memory-mapped store and its kinds.

The writers write them (:mod:`bsg.writers`: ``bsg extract-bev``, ``extract-pano``, ``extract-objects``, ``gt-bev``);
the navigator only reads them, through these classes: it never imports the detector or the writers.
"""

from bsg.features.base import FeatureStore, InMemoryFeatureStore, gather, gather_padded
from bsg.features.bev import BevStore, write_bev_store
from bsg.features.objects import ObjectStore, ViewpointObjects, write_object_store
from bsg.features.pano import DuetPanoStore, PanoStore, nearest_view, open_pano_store, write_pano_store
from bsg.features.store import MemmapStore, write_store

__all__ = ["FeatureStore", "InMemoryFeatureStore", "gather", "gather_padded", "BevStore", "write_bev_store",
           "MemmapStore", "write_store", "PanoStore", "DuetPanoStore", "open_pano_store", "nearest_view",
           "write_pano_store", "ObjectStore", "ViewpointObjects", "write_object_store"]
