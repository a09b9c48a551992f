"""Matterport3DSimulator connectivity files (``<scan>_connectivity.json``, ``scans.txt``) and the nav graph.

A connectivity file is a JSON array with one entry per panorama::

    {"image_id": str, "pose": [16 floats, row-major 4x4 skybox-to-world, z up], "included": bool,
     "visible": [bool] * N, "unobstructed": [bool] * N, "height": float (camera height above the floor, m)}

The navigation graph (the Matterport3DSimulator rule) has the included panoramas as nodes and an edge
``i - j`` wherever ``unobstructed[j]`` of node ``i`` (or the reverse) holds between two included nodes,
weighted by the Euclidean distance of the pose translations ``pose[3], pose[7], pose[11]``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from m3d2.errors import FormatError
from m3d2.io.atomic import write_text_atomic
from m3d2.io.text import is_finite_number, load_json, read_text

_KEYS = ("image_id", "pose", "included", "visible", "unobstructed", "height")


@dataclass
class ConnectivityNode:
    """One panorama of a connectivity file.

    ``pose`` is the (4, 4) float64 skybox-to-world transform (world: z up, metres); ``visible`` and
    ``unobstructed`` have one flag per entry of the file, in file order.
    """

    image_id: str
    pose: np.ndarray
    included: bool
    visible: list[bool] = field(default_factory=list)
    unobstructed: list[bool] = field(default_factory=list)
    height: float = 0.0

    @property
    def position(self) -> np.ndarray:
        """(3,) camera centre in the world (``pose[:3, 3]``), metres."""
        return np.asarray(self.pose, dtype=np.float64)[:3, 3]


def _is_bool_list(value, n: int) -> bool:
    return isinstance(value, list) and len(value) == n and all(isinstance(v, bool) for v in value)


_is_number = is_finite_number


def _parse_node(path, i: int, entry, n: int) -> ConnectivityNode:
    if not isinstance(entry, dict):
        raise FormatError(path, None, f"[{i}]", "an object", type(entry).__name__)
    for key in _KEYS:
        if key not in entry:
            raise FormatError(path, None, f"[{i}].{key}", "a value (key missing)")
    image_id = entry["image_id"]
    if not isinstance(image_id, str) or not image_id:
        raise FormatError(path, None, f"[{i}].image_id", "a non-empty string", image_id)
    pose = entry["pose"]
    if not (isinstance(pose, list) and len(pose) == 16 and all(_is_number(v) for v in pose)):
        raise FormatError(path, None, f"[{i}].pose", "16 finite numbers (row-major 4x4)", pose)
    if not isinstance(entry["included"], bool):
        raise FormatError(path, None, f"[{i}].included", "a boolean", entry["included"])
    for key in ("visible", "unobstructed"):
        if not _is_bool_list(entry[key], n):
            raise FormatError(path, None, f"[{i}].{key}", f"a list of {n} booleans (one per entry)", entry[key])
    if not _is_number(entry["height"]):
        raise FormatError(path, None, f"[{i}].height", "a finite number (metres)", entry["height"])
    return ConnectivityNode(
        image_id=image_id,
        pose=np.asarray(pose, dtype=np.float64).reshape(4, 4),
        included=entry["included"],
        visible=list(entry["visible"]),
        unobstructed=list(entry["unobstructed"]),
        height=float(entry["height"]),
    )


def read_connectivity(path: str | os.PathLike) -> list[ConnectivityNode]:
    """Read and validate a ``<scan>_connectivity.json`` file (unknown extra keys are allowed).

    Raises FormatError naming the file, the entry index and the field for a missing key, a wrong type,
    a non-finite pose, flag lists whose length is not the number of entries, or a repeated image id.
    ``unobstructed`` need not be symmetric (see :func:`unobstructed_is_symmetric`).
    """
    data = load_json(path, "connectivity file")
    if not isinstance(data, list):
        raise FormatError(path, None, "root", "a JSON array of panoramas", type(data).__name__)
    nodes = [_parse_node(path, i, entry, len(data)) for i, entry in enumerate(data)]
    seen: dict[str, int] = {}
    for i, node in enumerate(nodes):
        if node.image_id in seen:
            raise FormatError(path, None, f"[{i}].image_id", f"a unique id (also entry {seen[node.image_id]})",
                              node.image_id)
        seen[node.image_id] = i
    return nodes


def _node_json(node: ConnectivityNode, n: int) -> str:
    pose = np.asarray(node.pose, dtype=np.float64).reshape(-1)
    if pose.shape != (16,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"connectivity node {node.image_id!r}: pose must be 16 finite values")
    if len(node.visible) != n or len(node.unobstructed) != n:
        raise ValueError(f"connectivity node {node.image_id!r}: visible/unobstructed must have {n} flags")
    entry = {
        "image_id": node.image_id,
        "pose": [float(v) for v in pose],
        "included": bool(node.included),
        "visible": [bool(v) for v in node.visible],
        "unobstructed": [bool(v) for v in node.unobstructed],
        "height": float(node.height),
    }
    return json.dumps(entry, allow_nan=False)


def write_connectivity(path: str | os.PathLike, nodes: list[ConnectivityNode]) -> None:
    """Write ``nodes`` as a connectivity file: one entry per line, fixed key order, atomic.

    The bytes depend only on ``nodes`` (floats are written in their shortest round-trip form), so
    :func:`read_connectivity` gives back equal nodes.
    """
    n = len(nodes)
    lines = [_node_json(node, n) for node in nodes]
    write_text_atomic(path, "[\n" + ",\n".join(lines) + ("\n" if lines else "") + "]\n")


def unobstructed_is_symmetric(nodes: list[ConnectivityNode]) -> bool:
    """Whether ``unobstructed`` is a symmetric relation (real files are not always; the graph takes either)."""
    m = np.array([node.unobstructed for node in nodes], dtype=bool).reshape(len(nodes), len(nodes))
    return bool(np.array_equal(m, m.T))


def read_scans_txt(path: str | os.PathLike) -> list[str]:
    """Scan ids of ``connectivity/scans.txt``, one per line, in file order (blank lines skipped)."""
    out: list[str] = []
    seen: set[str] = set()
    for lineno, line in enumerate(read_text(path, "utf-8", "scans.txt").splitlines(), start=1):
        scan = line.strip()
        if not scan:
            continue
        if any(c.isspace() for c in scan):
            raise FormatError(path, lineno, "scan", "one scan id per line", scan)
        if scan in seen:
            raise FormatError(path, lineno, "scan", "each scan id once", scan)
        seen.add(scan)
        out.append(scan)
    return out


def write_scans_txt(path: str | os.PathLike, scans: list[str]) -> None:
    """Write one scan id per line (atomic)."""
    for scan in scans:
        if not scan or any(c.isspace() for c in scan):
            raise ValueError(f"bad scan id {scan!r}")
    write_text_atomic(path, "".join(f"{scan}\n" for scan in scans))


def nav_graph(nodes: list[ConnectivityNode]) -> nx.Graph:
    """The undirected navigation graph of one scan (Matterport3DSimulator rule, see the module docstring).

    Nodes are the included image ids (attribute ``position``: (3,) world position, metres); an edge
    ``(a, b)`` carries ``weight`` = Euclidean distance between the two positions, metres.
    """
    graph = nx.Graph()
    included = [i for i, node in enumerate(nodes) if node.included]
    for i in included:
        graph.add_node(nodes[i].image_id, position=nodes[i].position.copy())
    for i in included:
        for j in included:
            if j != i and nodes[i].unobstructed[j]:
                a, b = nodes[i], nodes[j]
                graph.add_edge(a.image_id, b.image_id, weight=float(np.linalg.norm(a.position - b.position)))
    return graph
