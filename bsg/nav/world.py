"""A navigation ``--data`` folder: connectivity graphs (loaded and solved once per scan) and task files.

Layout (what ``m3d2 synth`` writes; real users arrange the official files alike)::

    DIR/connectivity/<scan>_connectivity.json, scans.txt
    DIR/tasks/<R2R|REVERIE|R4R>_<split>.json, BBoxes.json (or the official BBox/<scan>_<viewpoint>.json folder)
"""

from __future__ import annotations

import os

from bsg.nav.graph import ScanGraph
from m3d2.errors import InputError
from m3d2.io.connectivity import read_connectivity, read_scans_txt
from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import BBoxEntry, read_bboxes_any

NAV_SPLITS = ("train", "val_seen", "val_unseen", "test")


class NavWorld:
    """Lazy, cached access to the graphs and task files of one ``--data`` folder."""

    def __init__(self, root: str | os.PathLike):
        self.paths = WorldPaths(root)
        if not self.paths.connectivity_dir.is_dir():
            raise InputError(f"{self.paths.connectivity_dir}: no connectivity folder (expected --data DIR holding "
                             "connectivity/ and tasks/)")
        self._graphs: dict[str, ScanGraph] = {}
        self._bboxes: dict[tuple[str, str], dict[int, BBoxEntry]] | None = None
        self._obj_vps: dict[tuple[str, int], frozenset[str]] | None = None

    def scans(self) -> list[str]:
        """Scan ids of ``connectivity/scans.txt``, or of the connectivity files present when it is absent."""
        txt = self.paths.connectivity_dir / "scans.txt"
        if txt.exists():
            return read_scans_txt(txt)
        suffix = "_connectivity.json"
        return sorted(p.name[: -len(suffix)] for p in self.paths.connectivity_dir.glob(f"*{suffix}"))

    def has_scan(self, scan: str) -> bool:
        return scan in self._graphs or self.paths.connectivity(scan).exists()

    def graph(self, scan: str) -> ScanGraph:
        """The nav graph of ``scan``, with all-pairs shortest paths computed on first use and cached."""
        graph = self._graphs.get(scan)
        if graph is None:
            path = self.paths.connectivity(scan)
            if not path.exists():
                raise InputError(f"{path}: no connectivity file for scan '{scan}'")
            graph = self._graphs[scan] = ScanGraph.from_nodes(scan, read_connectivity(path))
        return graph

    @property
    def bboxes_source(self):
        """``tasks/BBoxes.json``, else the official ``tasks/BBox/`` folder when only it exists."""
        return self.paths.bboxes_source

    def bboxes(self) -> dict[tuple[str, str], dict[int, BBoxEntry]]:
        """The object boxes of :attr:`bboxes_source` keyed by (scan, viewpoint), read once."""
        if self._bboxes is None:
            source = self.bboxes_source
            if not source.exists():
                raise InputError(f"{source}: missing, and no {self.paths.bbox_dir.name}/ folder either (REVERIE "
                                 "needs the goal viewpoints of each object)")
            self._bboxes = read_bboxes_any(source)
        return self._bboxes

    def object_viewpoints(self, scan: str, obj_id: int) -> frozenset[str]:
        """Viewpoints from which object ``obj_id`` of ``scan`` is visible (non-empty ``visible_pos``): the
        REVERIE goal set, built as the official evaluator builds it."""
        if self._obj_vps is None:
            table: dict[tuple[str, int], set[str]] = {}
            for (s, vp), objects in self.bboxes().items():
                for oid, entry in objects.items():
                    if entry.visible_pos:
                        table.setdefault((s, oid), set()).add(vp)
            self._obj_vps = {k: frozenset(v) for k, v in table.items()}
        return self._obj_vps.get((scan, obj_id), frozenset())

    def visible_objects(self, scan: str, viewpoint: str) -> list[int]:
        """Object ids visible from a viewpoint (ascending; [] when the boxes list none)."""
        objects = self.bboxes().get((scan, viewpoint), {})
        return sorted(oid for oid, entry in objects.items() if entry.visible_pos)
