"""The prediction table ``m3d2 eval`` reads: columns, validation, reading and writing.

One table with the columns :data:`PREDICTION_COLUMNS`, as a Parquet file, a Parquet dataset folder (hive
partitions allowed) or JSON lines (``.jsonl``, one object per line). Boxes are ego-frame
``(cx, cy, cz, dx, dy, dz, yaw)`` exactly as in the builder's ``boxes`` table (metres, radians, gravity
centre, full extents, yaw about +z); non-canonical boxes are accepted and canonicalised with
:func:`m3d2.geometry.canonical_boxes` on load (this changes no IoU). ``score`` is in [0, 1]. Extra columns
are ignored.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from m3d2.annotations import class_names
from m3d2.errors import FormatError, InputError
from m3d2.eval.checksums import checksum_record
from m3d2.eval.ground_truth import GroundTruth
from m3d2.geometry import canonical_boxes
from m3d2.io.atomic import write_bytes_atomic, write_text_atomic
from m3d2.shards.schema import BOX_COLUMNS

STRING_COLUMNS = ("scan", "viewpoint", "class_name")
NUMBER_COLUMNS = ("score", *BOX_COLUMNS)
PREDICTION_COLUMNS = (*STRING_COLUMNS, *NUMBER_COLUMNS)

# The one schema of a written prediction table: :func:`predictions_table` here and ``bsg predict`` build with it.
PREDICTION_SCHEMA = pa.schema(
    [(c, pa.string()) for c in STRING_COLUMNS] + [(c, pa.float64()) for c in NUMBER_COLUMNS]
)


class RowFormatError(FormatError):
    """A bad prediction row: a :class:`FormatError` that also names the 0-based ``row`` of the table
    (``line`` is the 1-based line for JSON lines, None for Parquet)."""

    def __init__(self, path, line: int | None, row: int, field: str, expected: str, got=None):
        super().__init__(path, line, field, expected, got)
        self.row = row
        where = self.path if line is None else f"{self.path}:{line}"
        self.args = (f"{where}: row {row}: {str(self)[len(where) + 2 :]}",)


@dataclass(frozen=True, eq=False)
class Predictions:
    """A validated prediction table: (N,) ``scan``, ``viewpoint``, ``class_name`` (str), ``score`` in [0, 1]
    and (N, 7) canonical ``boxes``. ``record`` describes the source; ``dropped`` counts rows removed by
    ``drop_invalid``, by reason."""

    scan: np.ndarray
    viewpoint: np.ndarray
    class_name: np.ndarray
    score: np.ndarray
    boxes: np.ndarray
    record: dict = field(default_factory=dict)
    dropped: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.score)


@dataclass
class _Columns:
    """Raw prediction columns before validation: values, null and wrong-type masks, row -> line."""

    path: str
    values: dict[str, np.ndarray]
    null: dict[str, np.ndarray]
    wrong_type: dict[str, np.ndarray]
    lines: np.ndarray | None
    n: int

    def where(self, row: int) -> int | None:
        return None if self.lines is None else int(self.lines[row])


def _is_string_type(t: pa.DataType) -> bool:
    if pa.types.is_dictionary(t):
        t = t.value_type
    return pa.types.is_string(t) or pa.types.is_large_string(t)


def _columns_from_table(table: pa.Table, path: str) -> _Columns:
    for c in PREDICTION_COLUMNS:
        if c not in table.column_names:
            raise FormatError(path, None, c, f"a column of the prediction table ({', '.join(PREDICTION_COLUMNS)})")
    values, null, wrong = {}, {}, {}
    for c in PREDICTION_COLUMNS:
        col = table[c]
        if c in STRING_COLUMNS:
            if not _is_string_type(col.type):
                raise FormatError(path, None, c, "a string column", str(col.type))
            values[c] = np.asarray(col.cast(pa.string()).to_pylist(), dtype=object)
        else:
            if not (pa.types.is_integer(col.type) or pa.types.is_floating(col.type)):
                raise FormatError(path, None, c, "a numeric column", str(col.type))
            values[c] = col.cast(pa.float64()).to_numpy()
        null[c] = col.is_null().to_numpy(zero_copy_only=False)
        wrong[c] = np.zeros(table.num_rows, dtype=bool)
    return _Columns(path, values, null, wrong, None, table.num_rows)


def _columns_from_jsonl(path: Path) -> _Columns:
    rows, lines = [], []
    with open(path, encoding="utf-8") as f:
        for lineno, text in enumerate(f, start=1):
            if not text.strip():
                continue
            try:
                obj = json.loads(text)
            except json.JSONDecodeError:
                obj = None
            if not isinstance(obj, dict):
                raise FormatError(path, lineno, "json", "one JSON object per line", text.strip())
            rows.append(obj)
            lines.append(lineno)
    n = len(rows)
    values, null, wrong = {}, {}, {}
    for c in PREDICTION_COLUMNS:
        raw = [r.get(c) for r in rows]
        if n and all(c not in r for r in rows):
            raise FormatError(path, None, c, f"a key of the prediction objects ({', '.join(PREDICTION_COLUMNS)})")
        null[c] = np.fromiter((v is None for v in raw), bool, n)
        if c in STRING_COLUMNS:
            wrong[c] = np.fromiter((v is not None and not isinstance(v, str) for v in raw), bool, n)
            values[c] = np.asarray([v if isinstance(v, str) else None for v in raw], dtype=object).reshape(n)
        else:
            numeric = [isinstance(v, int | float) and not isinstance(v, bool) for v in raw]
            wrong[c] = np.fromiter((v is not None and not ok for v, ok in zip(raw, numeric)), bool, n)
            values[c] = np.fromiter((float(v) if ok else math.nan for v, ok in zip(raw, numeric)), np.float64, n)
    return _Columns(str(path), values, null, wrong, np.asarray(lines, np.int64), n)


def _first(masks: dict[str, np.ndarray], row: int) -> str:
    return next(c for c, m in masks.items() if m[row])


def _validate(cols: _Columns, gt: GroundTruth, drop_invalid: bool) -> Predictions:
    n, v = cols.n, cols.values
    boxes = np.stack([v[c] for c in BOX_COLUMNS], 1) if n else np.zeros((0, 7))
    score = v["score"]
    known = set(class_names())
    index = gt.viewpoint_index
    vp_id = np.fromiter((index.get(k, -1) for k in zip(v["scan"].tolist(), v["viewpoint"].tolist())), np.int64, n)
    finite = {c: ~np.isfinite(v[c]) for c in BOX_COLUMNS}
    size = {c: v[c] <= 0 for c in ("dx", "dy", "dz")}

    # (reason, row mask, field of a row, expected, offending value of a row), checked in this order.
    checks: list[tuple[str, np.ndarray, Callable[[int], str], str, Callable[[int], object]]] = [
        ("missing value", np.any(list(cols.null.values()), 0) if n else np.zeros(0, bool),
         lambda r: _first(cols.null, r), "a value", lambda r: None),
        ("wrong type", np.any(list(cols.wrong_type.values()), 0) if n else np.zeros(0, bool),
         lambda r: _first(cols.wrong_type, r), "a string for scan/viewpoint/class_name, else a number",
         lambda r: "a value of another JSON type"),
        ("unknown class", np.fromiter((c not in known for c in v["class_name"].tolist()), bool, n),
         lambda r: "class_name", "a name from annotations/classes.csv", lambda r: v["class_name"][r]),
        ("unknown viewpoint", vp_id < 0, lambda r: "viewpoint", f"a viewpoint of split '{gt.split}' in the build",
         lambda r: f"{v['scan'][r]}/{v['viewpoint'][r]}"),
        ("non-finite box", ~np.isfinite(boxes).all(1), lambda r: _first(finite, r), "a finite number",
         lambda r: v[_first(finite, r)][r]),
        ("non-positive size", (boxes[:, 3:6] <= 0).any(1), lambda r: _first(size, r), "a size > 0 (metres)",
         lambda r: v[_first(size, r)][r]),
        ("score outside [0, 1]", ~((score >= 0) & (score <= 1)), lambda r: "score", "a number in [0, 1]",
         lambda r: score[r]),
    ]  # fmt: skip
    reason = np.full(n, -1)
    for k, (_, mask, *_rest) in enumerate(checks):
        reason[(reason < 0) & mask] = k
    bad = reason >= 0
    if bad.any() and not drop_invalid:
        r = int(np.argmax(bad))
        _, _, field_of, expected, got_of = checks[reason[r]]
        raise RowFormatError(cols.path, cols.where(r), r, field_of(r), expected, got_of(r))
    dropped = {checks[k][0]: int((reason == k).sum()) for k in range(len(checks)) if (reason == k).any()}
    keep = ~bad
    record = {"path": cols.path, "rows": n, "kept": int(keep.sum())}
    return Predictions(
        v["scan"][keep], v["viewpoint"][keep], v["class_name"][keep], score[keep],
        canonical_boxes(boxes[keep]), record, dropped,
    )  # fmt: skip


def predictions_from_table(
    table: pa.Table, gt: GroundTruth, source: str = "<table>", drop_invalid: bool = False
) -> Predictions:
    """Validate an in-memory prediction table against ``gt`` (see :func:`load_predictions`)."""
    return _validate(_columns_from_table(table, source), gt, drop_invalid)


def load_predictions(path: str | os.PathLike, gt: GroundTruth, drop_invalid: bool = False) -> Predictions:
    """Read and validate a prediction table (``.parquet`` file, Parquet dataset folder or ``.jsonl``).

    Rows with a missing value, a wrong type, an unknown class, a viewpoint not in ``gt``'s split, a non-finite
    box, a size <= 0 or a score outside [0, 1] raise :class:`RowFormatError` naming file, row, line (JSON
    lines) and field; with ``drop_invalid`` they are removed instead and counted by reason in ``dropped``.
    A missing column or a column of the wrong type is always an error.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"prediction file not found: {path}")
    if path.is_dir():
        table = ds.dataset(path, format="parquet", partitioning="hive").to_table()
        cols = _columns_from_table(table, str(path))
    elif path.suffix == ".parquet":
        try:
            table = pq.read_table(path)
        except pa.ArrowInvalid as e:
            raise FormatError(path, None, "file", "a Parquet file", str(e)) from e
        cols = _columns_from_table(table, str(path))
    elif path.suffix == ".jsonl":
        cols = _columns_from_jsonl(path)
    else:
        raise InputError(f"predictions must be a .parquet file, a Parquet dataset folder or a .jsonl file: {path}")
    preds = _validate(cols, gt, drop_invalid)
    preds.record.update(checksum_record(path))
    return preds


def oracle_predictions(gt: GroundTruth) -> Predictions:
    """The ground-truth boxes of the split as predictions with score 1.0 (must score exactly 1.0)."""
    n = len(gt.boxes)
    return Predictions(
        gt.scans[gt.box_viewpoint], gt.viewpoints[gt.box_viewpoint], gt.class_name, np.ones(n),
        canonical_boxes(gt.boxes), {"path": None, "oracle": True, "rows": n, "kept": n}, {},
    )  # fmt: skip


def predictions_table(scan, viewpoint, class_name, score, boxes) -> pa.Table:
    """A prediction table in :data:`PREDICTION_SCHEMA` from (N,) columns and (N, 7) boxes."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, len(BOX_COLUMNS))
    arrays = [pa.array(list(scan), pa.string()), pa.array(list(viewpoint), pa.string()),
              pa.array(list(class_name), pa.string()), pa.array(np.asarray(score, np.float64))]
    arrays += [pa.array(boxes[:, i]) for i in range(len(BOX_COLUMNS))]  # fmt: skip
    return pa.Table.from_arrays(arrays, schema=PREDICTION_SCHEMA)


def write_predictions(table: pa.Table, path: str | os.PathLike) -> None:
    """Write a prediction table atomically as ``.parquet`` or ``.jsonl`` (chosen by the suffix)."""
    path = Path(path)
    if path.suffix == ".parquet":
        sink = io.BytesIO()
        pq.write_table(table, sink)
        write_bytes_atomic(path, sink.getvalue())
    elif path.suffix == ".jsonl":
        rows = table.to_pylist()
        write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in rows))
    else:
        raise InputError(f"prediction output must end in .parquet or .jsonl: {path}")
