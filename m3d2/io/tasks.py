"""Instruction datasets: R2R / R4R (``R2R_<split>.json``), REVERIE (``REVERIE_<split>.json``) and ``BBoxes.json``.

R2R entry: ``{"distance", "scan", "path_id", "path": [viewpoint, ...], "heading", "instructions": [str, ...]}``,
``instr_id = "<path_id>_<j>"``; the test split has no ``distance`` and only the start viewpoint in ``path``.
REVERIE adds ``"objId"`` (the ``.house`` object index of the target), ``"id"`` (``"<path_id>_<objId>"``) and
``"instructions_l"``; ``instr_id = "<id>_<j>"`` (= ``"<path_id>_<objId>_<j>"``). The official test split has
``id`` but no ``path_id``. ``BBoxes.json`` maps ``"<scan>_<viewpoint>"`` to
``{"<objId>": {"name", "visible_pos": [int, ...], "bbox2d": [[x, y, w, h], ...]}}``; the official release ships
the same data as a folder ``BBox/`` of per-viewpoint files ``<scan>_<viewpoint>.json``, each
``{"<viewpoint>": {"<objId>": {...}}}`` (:func:`read_bbox_dir`; :func:`read_bboxes_any` takes either).

Keys a reader does not know (R4R's ``shortest_path``, REVERIE's ``ix``, ...) are kept in ``extra`` and written
back, so a file round-trips. Errors name the file, the entry index (and path_id) and the field: JSON line
numbers are lost after parsing, so the line is None and the index is part of the field, e.g. ``[12].path``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace

from m3d2.errors import FormatError
from m3d2.io.atomic import write_text_atomic
from m3d2.io.text import is_finite_number, load_json

SCAN_ID_LENGTH = 11
_R2R_KEYS = ("distance", "scan", "path_id", "path", "heading", "instructions")
_REVERIE_KEYS = (*_R2R_KEYS, "objId", "id", "instructions_l")


@dataclass
class R2RItem:
    """One R2R (or R4R) path with its instructions. ``heading`` in radians (Matterport3DSimulator convention),
    ``distance`` in metres (None on the test split)."""

    path_id: int | None
    scan: str
    path: list[str]
    heading: float
    instructions: list[str]
    distance: float | None = None
    extra: dict = field(default_factory=dict)

    def instr_id(self, j: int) -> str:
        return f"{self.path_id}_{j}"

    @property
    def label(self) -> str:
        """How error messages name the entry: ``path_id N`` (or ``id X`` where a REVERIE test entry has none)."""
        return f"path_id {self.path_id}"

    @property
    def instr_ids(self) -> list[str]:
        return [self.instr_id(j) for j in range(len(self.instructions))]


@dataclass
class ReverieItem(R2RItem):
    """One REVERIE path: an R2R path plus the target object ``obj_id`` (None where a test file omits it);
    ``path_id`` is None where a test file omits it (then ``id`` names the entry)."""

    obj_id: int | None = None
    id: str = ""
    instructions_l: list[str] = field(default_factory=list)

    def instr_id(self, j: int) -> str:
        if self.obj_id is None or self.path_id is None:
            return f"{self.id}_{j}"
        return f"{self.path_id}_{self.obj_id}_{j}"

    @property
    def label(self) -> str:
        return f"id {self.id}" if self.path_id is None else f"path_id {self.path_id}"


@dataclass
class BBoxEntry:
    """One object seen from one viewpoint: its name, the discretised view indices it is visible in and
    one 2D box per view (``[x, y, w, h]`` pixels as in the official file)."""

    name: str
    visible_pos: list[int]
    bbox2d: list[list[float]]


_is_number = is_finite_number


def _is_str_list(value) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


_load_json = load_json


def _where(i: int, key: str, label=None) -> str:
    return f"[{i}].{key}" if label is None else f"[{i}].{key} ({label})"


def _parse_r2r_fields(path, i: int, entry, *, known: tuple[str, ...], id_names_entry: bool = False) -> dict:
    """The R2R fields of one entry; with ``id_names_entry`` (REVERIE) ``path_id`` may be absent when a non-empty
    string ``id`` names the entry (the official test split)."""
    if not isinstance(entry, dict):
        raise FormatError(path, None, f"[{i}]", "an object", type(entry).__name__)
    path_id = entry.get("path_id")
    id_ = entry.get("id")
    if path_id is None and id_names_entry and isinstance(id_, str) and id_:
        label = f"id {id_}"
    elif not isinstance(path_id, int) or isinstance(path_id, bool):
        expected = "an integer (or, without it, a non-empty string 'id')" if id_names_entry else "an integer"
        raise FormatError(path, None, _where(i, "path_id"), expected, path_id)
    else:
        label = f"path_id {path_id}"
    for key in ("scan", "path", "heading", "instructions"):
        if key not in entry:
            raise FormatError(path, None, _where(i, key, label), "a value (key missing)")
    scan = entry["scan"]
    if not isinstance(scan, str) or not scan:
        raise FormatError(path, None, _where(i, "scan", label), "a scan id", scan)
    vps = entry["path"]
    if not (_is_str_list(vps) and vps and all(vps)):
        raise FormatError(path, None, _where(i, "path", label), "a non-empty list of viewpoint ids", vps)
    if not _is_number(entry["heading"]):
        raise FormatError(path, None, _where(i, "heading", label), "a finite number (radians)", entry["heading"])
    if not (_is_str_list(entry["instructions"]) and entry["instructions"]):
        raise FormatError(path, None, _where(i, "instructions", label), "a non-empty list of strings",
                          entry["instructions"])
    distance = entry.get("distance")
    if distance is not None and not (_is_number(distance) and distance >= 0):
        raise FormatError(path, None, _where(i, "distance", label), "a finite number of metres >= 0", distance)
    return {
        "path_id": path_id,
        "label": label,
        "scan": scan,
        "path": list(vps),
        "heading": float(entry["heading"]),
        "instructions": list(entry["instructions"]),
        "distance": None if distance is None else float(distance),
        "extra": {k: v for k, v in entry.items() if k not in known},
    }


def _check_unique(path, ids: list[tuple[int, str]]) -> None:
    seen: dict[str, int] = {}
    for i, key in ids:
        if key in seen:
            raise FormatError(path, None, f"[{i}]", f"a unique instruction id (also entry {seen[key]})", key)
        seen[key] = i


def read_r2r(path: str | os.PathLike) -> list[R2RItem]:
    """Read and validate an R2R (or R4R) file. Instruction ids must be unique across the file."""
    data = _load_json(path)
    if not isinstance(data, list):
        raise FormatError(path, None, "root", "a JSON array of paths", type(data).__name__)
    items = []
    for i, entry in enumerate(data):
        fields = _parse_r2r_fields(path, i, entry, known=_R2R_KEYS)
        del fields["label"]
        items.append(R2RItem(**fields))
    _check_unique(path, [(i, str(item.path_id)) for i, item in enumerate(items)])
    return items


def read_reverie(path: str | os.PathLike) -> list[ReverieItem]:
    """Read and validate a REVERIE file (``objId`` may be absent or null only where there is no target, ``path_id``
    only where ``id`` names the entry: the official test split has neither)."""
    data = _load_json(path)
    if not isinstance(data, list):
        raise FormatError(path, None, "root", "a JSON array of paths", type(data).__name__)
    items = []
    for i, entry in enumerate(data):
        fields = _parse_r2r_fields(path, i, entry, known=_REVERIE_KEYS, id_names_entry=True)
        pid = fields.pop("label")
        obj_id = entry.get("objId")
        if obj_id is not None and (not isinstance(obj_id, int) or isinstance(obj_id, bool)):
            raise FormatError(path, None, _where(i, "objId", pid), "an integer object index", obj_id)
        id_ = entry.get("id", "")
        if not isinstance(id_, str) or ((obj_id is None or fields["path_id"] is None) and not id_):
            raise FormatError(path, None, _where(i, "id", pid), "a string (required when objId or path_id is absent)",
                              id_)
        instructions_l = entry.get("instructions_l", [])
        if not _is_str_list(instructions_l):
            raise FormatError(path, None, _where(i, "instructions_l", pid), "a list of strings", instructions_l)
        items.append(ReverieItem(**fields, obj_id=obj_id, id=id_, instructions_l=list(instructions_l)))
    _check_unique(path, [(i, item.instr_id(0)) for i, item in enumerate(items)])
    return items


def _item_dict(item: R2RItem) -> dict:
    out = {"distance": item.distance, "scan": item.scan, "path_id": item.path_id, "path": list(item.path),
           "heading": float(item.heading), "instructions": list(item.instructions)}
    if item.path_id is None:
        if not isinstance(item, ReverieItem) or not item.id:
            raise ValueError("an entry without path_id needs a REVERIE id")
        del out["path_id"]
    else:
        out["path_id"] = int(item.path_id)
    if item.distance is None:
        del out["distance"]
    else:
        out["distance"] = float(item.distance)
    if isinstance(item, ReverieItem):
        if item.obj_id is not None:
            out["objId"] = int(item.obj_id)
        out["id"] = item.id
        out["instructions_l"] = list(item.instructions_l)
    for key in sorted(item.extra):
        if key in out:
            raise ValueError(f"{item.label}: extra key {key!r} shadows a field")
        out[key] = item.extra[key]
    return out


def _write_lines(path, entries: list[str], open_: str = "[", close: str = "]") -> None:
    body = ",\n".join(entries)
    write_text_atomic(path, f"{open_}\n{body}{chr(10) if entries else ''}{close}\n")


def write_r2r(path: str | os.PathLike, items: list[R2RItem]) -> None:
    """Write items as an R2R/R4R file: one entry per line, fixed key order (extra keys sorted), atomic."""
    _write_lines(path, [json.dumps(_item_dict(item), allow_nan=False, ensure_ascii=False) for item in items])


def write_reverie(path: str | os.PathLike, items: list[ReverieItem]) -> None:
    """Write items as a REVERIE file (same layout as :func:`write_r2r`)."""
    write_r2r(path, items)


def hide_goal(item: R2RItem) -> R2RItem:
    """The official test-split form of ``item``: the start viewpoint only, no distance and, for REVERIE, no
    ``path_id`` (the entry keeps its ``id``, so its instruction ids do not change); every other field as it is."""
    hidden = replace(item, path=item.path[:1], distance=None)
    return replace(hidden, path_id=None) if isinstance(item, ReverieItem) else hidden


def split_scan_viewpoint(key: str) -> tuple[str, str] | None:
    """Split a ``"<scan>_<viewpoint>"`` key: the scan is the first 11 characters; None if malformed."""
    if len(key) <= SCAN_ID_LENGTH + 1 or key[SCAN_ID_LENGTH] != "_":
        return None
    return key[:SCAN_ID_LENGTH], key[SCAN_ID_LENGTH + 1 :]


def _parse_bbox(path, key: str, obj: str, value) -> BBoxEntry:
    where = f"{key}.{obj}"
    if not isinstance(value, dict):
        raise FormatError(path, None, where, "an object with name, visible_pos, bbox2d", value)
    for k in ("name", "visible_pos", "bbox2d"):
        if k not in value:
            raise FormatError(path, None, f"{where}.{k}", "a value (key missing)")
    if not isinstance(value["name"], str):
        raise FormatError(path, None, f"{where}.name", "a string", value["name"])
    vis = value["visible_pos"]
    if not (isinstance(vis, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in vis)):
        raise FormatError(path, None, f"{where}.visible_pos", "a list of integers", vis)
    boxes = value["bbox2d"]
    if not (isinstance(boxes, list) and all(isinstance(b, list) and all(_is_number(x) for x in b) for b in boxes)):
        raise FormatError(path, None, f"{where}.bbox2d", "a list of lists of finite numbers", boxes)
    return BBoxEntry(value["name"], list(vis), [[float(x) for x in b] for b in boxes])


def _parse_objects(path, key: str, objects) -> dict[int, BBoxEntry]:
    if not isinstance(objects, dict):
        raise FormatError(path, None, key, "an object keyed by objId", type(objects).__name__)
    entry: dict[int, BBoxEntry] = {}
    for obj, value in objects.items():
        if not (obj.lstrip("-").isdigit() and len(obj) <= 18):
            raise FormatError(path, None, f"{key}.{obj}", "an integer objId", obj)
        entry[int(obj)] = _parse_bbox(path, key, obj, value)
    return entry


def read_bboxes(path: str | os.PathLike) -> dict[tuple[str, str], dict[int, BBoxEntry]]:
    """Read ``BBoxes.json`` into ``{(scan, viewpoint): {objId: BBoxEntry}}``.

    The key ``"<scan>_<viewpoint>"`` is split after the 11-character scan id (viewpoint ids may hold
    underscores); object keys must be integers written as strings.
    """
    data = _load_json(path)
    if not isinstance(data, dict):
        raise FormatError(path, None, "root", "a JSON object keyed by '<scan>_<viewpoint>'", type(data).__name__)
    out: dict[tuple[str, str], dict[int, BBoxEntry]] = {}
    for key, objects in data.items():
        parts = split_scan_viewpoint(key)
        if parts is None:
            raise FormatError(path, None, key, f"a key '<scan>_<viewpoint>' with a {SCAN_ID_LENGTH}-character scan id")
        out[parts] = _parse_objects(path, key, objects)
    return out


def read_bbox_file(path: str | os.PathLike) -> tuple[tuple[str, str], dict[int, BBoxEntry]]:
    """Read one official per-viewpoint file ``BBox/<scan>_<viewpoint>.json``: ``{"<viewpoint>": {objId: ...}}``.
    Returns ``((scan, viewpoint), {objId: BBoxEntry})``; the single key must be the viewpoint of the file name."""
    name = os.path.basename(os.fspath(path))
    parts = split_scan_viewpoint(name[:-5]) if name.endswith(".json") else None
    if parts is None:
        raise FormatError(path, None, "file name", f"'<scan>_<viewpoint>.json' with a {SCAN_ID_LENGTH}-character "
                          "scan id", name)
    data = _load_json(path)
    if not isinstance(data, dict) or len(data) != 1:
        raise FormatError(path, None, "root", f"a JSON object with the one key '{parts[1]}' (the viewpoint)",
                          type(data).__name__ if not isinstance(data, dict) else f"{len(data)} keys")
    key, objects = next(iter(data.items()))
    if key not in (parts[1], f"{parts[0]}_{parts[1]}"):
        raise FormatError(path, None, "root", f"the key '{parts[1]}' (the viewpoint of the file name)", key)
    return parts, _parse_objects(path, key, objects)


def read_bbox_dir(folder: str | os.PathLike) -> dict[tuple[str, str], dict[int, BBoxEntry]]:
    """Read the official ``BBox/`` folder (one ``<scan>_<viewpoint>.json`` per viewpoint, see
    :func:`read_bbox_file`) into the same ``{(scan, viewpoint): {objId: BBoxEntry}}`` as :func:`read_bboxes`."""
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise FormatError(folder, None, "folder", "a BBox/ folder of <scan>_<viewpoint>.json files", "missing")
    out: dict[tuple[str, str], dict[int, BBoxEntry]] = {}
    for name in sorted(os.listdir(folder)):
        if name.endswith(".json"):
            key, objects = read_bbox_file(os.path.join(folder, name))
            out[key] = objects
    return out


def read_bboxes_any(path: str | os.PathLike) -> dict[tuple[str, str], dict[int, BBoxEntry]]:
    """``BBoxes.json`` (a file) or the official ``BBox/`` folder (a folder), whichever ``path`` is."""
    return read_bbox_dir(path) if os.path.isdir(path) else read_bboxes(path)


def write_bboxes(path: str | os.PathLike, data: dict[tuple[str, str], dict[int, BBoxEntry]]) -> None:
    """Write ``BBoxes.json``: keys sorted, one viewpoint per line, atomic."""
    lines = []
    for scan, vp in sorted(data):
        if len(scan) != SCAN_ID_LENGTH:
            raise ValueError(f"scan id {scan!r} must have {SCAN_ID_LENGTH} characters")
        objects = {
            str(obj): {"name": e.name, "visible_pos": [int(v) for v in e.visible_pos],
                       "bbox2d": [[float(x) for x in b] for b in e.bbox2d]}
            for obj, e in sorted(data[(scan, vp)].items())
        }
        lines.append(f"{json.dumps(f'{scan}_{vp}')}: {json.dumps(objects, allow_nan=False, ensure_ascii=False)}")
    _write_lines(path, lines, "{", "}")
