"""Per-viewpoint feature stores: the protocol a policy reads panoramic / BEV features through.

A store maps a ``(scan, viewpoint)`` key to one array whose shape is the same for every key: (121, D) BEV cells
(:class:`~bsg.features.bev.BevStore`, cell i = h * bev_w + w), (V, D) panoramic views
(:class:`~bsg.features.pano.PanoStore`, V = 18 raw views or 36 DUET views). :class:`InMemoryFeatureStore` serves
tests and small runs.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from m3d2.errors import InputError


@runtime_checkable
class FeatureStore(Protocol):
    """Read-only per-viewpoint features."""

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        """The features of one viewpoint; raises InputError for an unknown key."""
        ...


class InMemoryFeatureStore:
    """A dict-backed :class:`FeatureStore`; every array must have the same shape and dtype."""

    def __init__(self, features: Mapping[tuple[str, str], np.ndarray]):
        self._features = {key: np.asarray(value) for key, value in features.items()}
        shapes = {(v.shape, v.dtype) for v in self._features.values()}
        if len(shapes) > 1:
            raise InputError(f"feature store: arrays differ in shape/dtype: {sorted(map(str, shapes))}")

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        try:
            return self._features[(scan, viewpoint)]
        except KeyError:
            raise InputError(f"feature store: no features for scan '{scan}' viewpoint '{viewpoint}'") from None

    def __len__(self) -> int:
        return len(self._features)

    def keys(self) -> Iterable[tuple[str, str]]:
        return self._features.keys()


def gather(store: FeatureStore, keys: Sequence[tuple[str, str]]) -> np.ndarray:
    """Stack the features of ``keys``: (len(keys), *feature_shape)."""
    return np.stack([store.get(scan, vp) for scan, vp in keys])


def gather_padded(store: FeatureStore, keys: Sequence[Sequence[tuple[str, str]]], width: int) -> np.ndarray:
    """(B, width, *feature_shape) features of B key lists, zero-padded on the right (e.g. candidates)."""
    rows = [k for ks in keys for k in ks]
    if not rows:
        raise InputError("feature store: nothing to gather (every key list is empty)")
    flat = gather(store, rows)
    out = np.zeros((len(keys), width, *flat.shape[1:]), dtype=flat.dtype)
    start = 0
    for b, ks in enumerate(keys):
        out[b, : len(ks)] = flat[start : start + len(ks)]
        start += len(ks)
    return out
