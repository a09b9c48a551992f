"""``m3d2 validate DIR``: check a build folder and print one line per problem (exit code 1 when there is any).

Checks: the manifest (format, per-scan status); every output file against its manifest size and checksum,
and no table or MCAP file that the manifest does not list; the schema of every Parquet file; per scan the
references between the tables (cameras 0..5 of every viewpoint, boxes of known viewpoints and objects,
class names and ids from ``annotations/classes.csv``, ``num_boxes`` and the manifest counts), finite values,
canonical positive boxes, ego boxes equal to the world boxes shifted by the viewpoint, distances, visibility
bitmasks in 1..63, rigid ``cam2ego`` and valid K; the MCAP summary (message count per viewpoint); no temporary
file of a killed build left in the folder. A ``--with-depth`` build's depth table is checked too: its rows are the
cameras rows in order, one row group per viewpoint, each PNG's size and sha256 match its row and its header is a
single-channel 16-bit PNG of the camera's size; the MCAP holds six depth messages more per viewpoint. With
``--inputs`` the source files are re-hashed against the manifest and the cameras (and depth) table; with
``--deep`` every source JPEG and every stored depth PNG is decoded (about 20 ms per 1280x1024 image).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from mcap.reader import make_reader

from m3d2.annotations import SPLITS, load_classes
from m3d2.errors import FormatError
from m3d2.io.images import verify_jpeg
from m3d2.io.text import read_bytes
from m3d2.shards.depth import check_depth_png, decode_depth_png
from m3d2.shards.fingerprint import file_record, record_matches, sha256_bytes
from m3d2.shards.manifest import read_manifest, scans_folder
from m3d2.shards.schema import (
    ALL_SCHEMAS,
    ALL_TABLES,
    BOX_COLUMNS,
    DEPTH_TABLE,
    MCAP_DIR,
    NUM_CAMERAS,
    TABLES,
    build_temporaries,
    scan_outputs,
)

# Per viewpoint: /tf, six calibrations, six images, /boxes (and six depth images with --with-depth); per scan:
# /objects.
MESSAGES_PER_VIEWPOINT = 2 + 2 * NUM_CAMERAS
TOL = 1e-6


class Problems:
    """Collects one line per problem; ``rows`` lists offending row indices (the first few are named)."""

    def __init__(self):
        self.lines: list[str] = []

    def add(self, where, what: str, rows=None) -> None:
        if rows is not None:
            rows = np.flatnonzero(rows) if np.asarray(rows).dtype == bool else np.asarray(rows)
            if not len(rows):
                return
            shown = ", ".join(map(str, rows[:5].tolist())) + (f" and {len(rows) - 5} more" if len(rows) > 5 else "")
            what = f"rows {shown}: {what}"
        self.lines.append(f"{where}: {what}")


def _col(table, name) -> np.ndarray:
    return table[name].to_numpy(zero_copy_only=False)


def _check_schema(problems: Problems, path: Path, table: str) -> bool:
    schema = pq.read_schema(path)
    expected = ALL_SCHEMAS[table]
    ok = True
    for field in expected:
        if field.name not in schema.names:
            problems.add(path, f"column '{field.name}' missing")
            ok = False
        elif (got := schema.field(field.name).type) != field.type:
            problems.add(path, f"column '{field.name}': expected type {field.type}, got {got}")
            ok = False
    return ok


def _check_boxes(problems: Problems, where: Path, boxes: np.ndarray) -> None:
    problems.add(where, "non-finite box values", ~np.isfinite(boxes).all(axis=1))
    problems.add(where, "box sizes must be > 0", ~(boxes[:, 3:6] > 0).all(axis=1))
    problems.add(where, "not canonical (dx < dy)", boxes[:, 3] < boxes[:, 4])
    yaw = boxes[:, 6]
    problems.add(where, "not canonical (yaw outside [-pi/2, pi/2))", (yaw < -np.pi / 2) | (yaw >= np.pi / 2))


def check_depth(problems: Problems, path: Path, scan: str, names: np.ndarray, cams, deep: bool = False) -> None:
    """Checks of a scan's depth table against its viewpoint ``names`` and ``cams`` table (see the module
    docstring); ``deep`` decodes every PNG. Reads one row group (viewpoint) at a time."""
    size = {(v, int(k)): (int(w), int(h)) for v, k, w, h in zip(
        _col(cams, "viewpoint").tolist(), _col(cams, "camera"), _col(cams, "width"), _col(cams, "height"))}
    f = pq.ParquetFile(path)
    groups = [f.metadata.row_group(g).num_rows for g in range(f.metadata.num_row_groups)]
    if groups != [NUM_CAMERAS] * len(names):
        problems.add(path, f"expected one row group of {NUM_CAMERAS} rows per viewpoint ({len(names)}), got row "
                     f"groups of {groups[:5]}{' ...' if len(groups) > 5 else ''} rows")
    row = 0
    for g in range(f.metadata.num_row_groups):
        t = f.read_row_group(g)
        problems.add(path, f"scan column is not '{scan}'", np.flatnonzero(_col(t, "scan") != scan) + row)
        keys = list(zip(_col(t, "viewpoint").tolist(), _col(t, "camera").tolist()))
        expected = [(names[g], k) for k in range(NUM_CAMERAS)] if g < len(names) else []
        if keys != expected:
            problems.add(path, f"row group {g}: expected the cameras 0..{NUM_CAMERAS - 1} of viewpoint "
                         f"{names[g] if g < len(names) else '(none)'}, got {keys[:2]}{' ...' if len(keys) > 2 else ''}")
        for i, (key, png, n, digest) in enumerate(zip(keys, t["png"].to_pylist(), _col(t, "image_bytes").tolist(),
                                                      _col(t, "image_sha256").tolist())):
            where = f"rows {row + i}"
            if png is None or len(png) != n or sha256_bytes(png) != digest:
                problems.add(path, f"{where}: png bytes differ from image_bytes / image_sha256 (a corrupted entry)")
                continue
            try:
                check_depth_png(where, png, size.get(key))
                if deep:
                    decode_depth_png(png, where)
            except FormatError as e:
                problems.add(path, str(e))
        row += t.num_rows
    cam_rows = cams.num_rows
    if row != cam_rows:
        problems.add(path, f"{row} rows, the cameras table has {cam_rows}")


def check_scan(problems: Problems, root: Path, scan: str, entry: dict, classes, depth: bool = False,
               deep: bool = False) -> dict:
    """Checks of one ok scan's four tables (and its depth table when ``depth``; ``deep`` decodes its PNGs);
    returns its counts as found in the tables."""
    files = scan_outputs(root, entry["split"], scan, depth=depth)
    tables = ALL_TABLES if depth else TABLES
    if not all(_check_schema(problems, files[t], t) for t in tables if files[t].is_file()):
        return {}
    t = {name: pq.read_table(files[name]) for name in TABLES}
    for name, table in t.items():
        problems.add(files[name], f"scan column is not '{scan}'", _col(table, "scan") != scan)
    vp, cams, boxes, objs = t["viewpoints"], t["cameras"], t["boxes"], t["objects"]

    names = _col(vp, "viewpoint")
    index = {n: i for i, n in enumerate(names.tolist())}
    if len(index) != len(names):
        problems.add(files["viewpoints"], "repeated viewpoint names")
    pos = np.stack([_col(vp, c) for c in ("x", "y", "z")], axis=1).astype(np.float64).reshape(-1, 3)
    problems.add(files["viewpoints"], "non-finite position", ~np.isfinite(pos).all(axis=1))
    height = vp["height"].to_numpy(zero_copy_only=False).astype(np.float64)  # null -> NaN
    problems.add(files["viewpoints"], "height must be finite and > 0 (or null)",
                 ~np.isnan(height) & ~(np.isfinite(height) & (height > 0)))
    problems.add(files["viewpoints"], "index must be 0..V-1 in row order", _col(vp, "index") != np.arange(len(names)))

    cam_vp = np.array([index.get(n, -1) for n in _col(cams, "viewpoint").tolist()], dtype=np.int64)
    problems.add(files["cameras"], "viewpoint not in the viewpoints table", cam_vp < 0)
    pairs = set(zip(cam_vp.tolist(), _col(cams, "camera").tolist()))
    missing = [names[v] for v in range(len(names)) if not all((v, k) in pairs for k in range(NUM_CAMERAS))]
    if missing or cams.num_rows != NUM_CAMERAS * len(names):
        problems.add(files["cameras"], f"expected cameras 0..5 of each of the {len(names)} viewpoints once, got "
                     f"{cams.num_rows} rows" + (f" (incomplete: {missing[0]})" if missing else ""))
    K = np.asarray(cams["K"].combine_chunks().flatten(), dtype=np.float64).reshape(-1, 3, 3)
    T = np.asarray(cams["cam2ego"].combine_chunks().flatten(), dtype=np.float64).reshape(-1, 4, 4)
    problems.add(files["cameras"], "K must be finite [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0",
                 ~np.isfinite(K).all(axis=(1, 2)) | ~(K[:, 0, 0] > 0) | ~(K[:, 1, 1] > 0)
                 | (np.abs(K[:, 2] - [0, 0, 1]).max(axis=1) > 0) | (K[:, 0, 1] != 0) | (K[:, 1, 0] != 0))
    R = T[:, :3, :3]
    ortho = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2)) if len(R) else np.zeros(0)
    problems.add(files["cameras"], "cam2ego must be rigid (finite, orthonormal rotation, det +1, last row 0 0 0 1)",
                 ~np.isfinite(T).all(axis=(1, 2)) | (ortho > 1e-6) | (np.linalg.det(R) < 0)
                 | (np.abs(T[:, 3] - [0, 0, 0, 1]).max(axis=1) > 0))
    problems.add(files["cameras"], "width and height must be > 0",
                 (_col(cams, "width") <= 0) | (_col(cams, "height") <= 0))
    if depth:
        check_depth(problems, files[DEPTH_TABLE], scan, names, cams, deep)

    obj_ids = _col(objs, "object_id")
    obj_index = {int(o): i for i, o in enumerate(obj_ids.tolist())}
    if len(obj_index) != len(obj_ids):
        problems.add(files["objects"], "repeated object ids")
    world = np.stack([_col(objs, c) for c in BOX_COLUMNS], axis=1).astype(np.float64).reshape(-1, 7)
    _check_boxes(problems, files["objects"], world)
    problems.add(files["objects"], "num_points must be >= 3", _col(objs, "num_points") < 3)

    for table, path in ((objs, files["objects"]), (boxes, files["boxes"])):
        cid = _col(table, "class_id")
        cname = _col(table, "class_name")
        bad = (cid < 0) | (cid >= len(classes))
        bad |= np.array([not b and classes[int(c)].name != n for b, c, n in zip(bad, cid, cname)], dtype=bool)
        problems.add(path, "class_name / class_id not a pair of annotations/classes.csv", bad)

    box_vp = np.array([index.get(n, -1) for n in _col(boxes, "viewpoint").tolist()], dtype=np.int64)
    box_obj = np.array([obj_index.get(int(o), -1) for o in _col(boxes, "object_id").tolist()], dtype=np.int64)
    problems.add(files["boxes"], "viewpoint not in the viewpoints table", box_vp < 0)
    problems.add(files["boxes"], "object_id not in the objects table", box_obj < 0)
    ego = np.stack([_col(boxes, c) for c in BOX_COLUMNS], axis=1).astype(np.float64).reshape(-1, 7)
    _check_boxes(problems, files["boxes"], ego)
    known = (box_vp >= 0) & (box_obj >= 0)
    expect = world[np.where(known, box_obj, 0)].copy()
    expect[:, :3] -= pos[np.where(known, box_vp, 0)] if len(pos) else 0
    diff = np.abs(ego - expect)  # both canonical, so the sizes and yaw are equal too
    problems.add(files["boxes"], "ego box differs from the object's world box minus the viewpoint position",
                 known & (diff.max(axis=1) > TOL))
    distance = _col(boxes, "distance")
    problems.add(files["boxes"], "distance differs from |(cx, cy, cz)|",
                 ~(np.abs(distance - np.linalg.norm(ego[:, :3], axis=1)) <= TOL))
    vis = _col(boxes, "visible_cams").astype(np.int64)
    problems.add(files["boxes"], "visible_cams must be in 1..63", (vis < 1) | (vis > 63))
    pairs = list(zip(box_vp.tolist(), box_obj.tolist()))
    if len(set(pairs)) != len(pairs):
        problems.add(files["boxes"], "a (viewpoint, object) pair appears twice")
    per_vp = np.bincount(box_vp[box_vp >= 0], minlength=len(names))
    problems.add(files["viewpoints"], "num_boxes differs from the rows of the boxes table",
                 _col(vp, "num_boxes") != per_vp)
    return {"viewpoints": len(names), "viewpoints_with_boxes": int((per_vp > 0).sum()), "boxes": boxes.num_rows,
            "objects": objs.num_rows}


def check_mcap(problems: Problems, path: Path, num_viewpoints: int, depth: bool = False) -> None:
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as e:  # any decoding error of the file is a problem to report, not a crash
        problems.add(path, f"unreadable MCAP ({type(e).__name__}: {e})")
        return
    if summary is None or summary.statistics is None:
        problems.add(path, "MCAP without a summary section")
        return
    expected = 1 + (MESSAGES_PER_VIEWPOINT + (NUM_CAMERAS if depth else 0)) * num_viewpoints
    if summary.statistics.message_count != expected:
        problems.add(path, f"expected {expected} messages ({num_viewpoints} viewpoints), got "
                     f"{summary.statistics.message_count}")


def check_inputs(problems: Problems, root: Path, scans_root: Path, connectivity: Path | None, scan: str,
                 entry: dict) -> None:
    """Re-hash the source files of one scan against the manifest and the cameras table."""
    for key, record in entry["inputs"].items():
        if key in ("images", "depth_images") or key == "connectivity" and connectivity is None:
            continue
        base = connectivity if key == "connectivity" else scans_root
        path = base / record["path"]
        if not path.is_file() or file_record(path, base) != record:
            problems.add(path, f"input {key} changed since the build (size or sha256 differs)")
    cams = pq.read_table(scan_outputs(root, entry["split"], scan)["cameras"], columns=["image", "image_sha256"])
    for image, digest in zip(_col(cams, "image").tolist(), _col(cams, "image_sha256").tolist()):
        path = scans_root / image
        if not path.is_file() or file_record(path, scans_root)["sha256"] != digest:
            problems.add(path, "source image missing or changed since the build")
    depth = scan_outputs(root, entry["split"], scan, depth=True)[DEPTH_TABLE]
    if "depth_images" not in entry["inputs"] or not depth.is_file():
        return
    depth = pq.read_table(depth, columns=["image", "image_sha256"])
    for image, digest in zip(_col(depth, "image").tolist(), _col(depth, "image_sha256").tolist()):
        path = scans_root / image
        if not path.is_file() or file_record(path, scans_root)["sha256"] != digest:
            problems.add(path, "source depth image missing or changed since the build")


def check_images(problems: Problems, root: Path, scans_root: Path, scan: str, entry: dict) -> None:
    """Decode every source JPEG of one scan (:func:`m3d2.io.images.verify_jpeg`, about 20 ms per 1280x1024
    image) at the size its cameras-table row records."""
    cams = pq.read_table(scan_outputs(root, entry["split"], scan)["cameras"], columns=["image", "width", "height"])
    for image, w, h in zip(*(_col(cams, c).tolist() for c in ("image", "width", "height"))):
        path = scans_root / image
        try:
            verify_jpeg(path, read_bytes(path, "colour image"), (w, h))
        except FormatError as e:
            problems.add(path, str(e).removeprefix(f"{path}: "))


def validate_build(root: str | os.PathLike, inputs: bool = False, scans_root: str | os.PathLike | None = None,
                   deep: bool = False) -> list[str]:
    """Every problem of the build folder ``root``, one line each (empty when the build is valid). ``inputs``
    re-hashes the source files, ``deep`` decodes every source image."""
    root = Path(root)
    problems = Problems()
    try:
        manifest = read_manifest(root)
    except FormatError as e:
        return [str(e)]
    config = manifest["config"]
    with_depth = config.get("with_depth", False) is True
    scans_root = Path(scans_root) if scans_root is not None else scans_folder(root, manifest)
    classes = load_classes()
    listed: set[Path] = set()
    for scan, entry in manifest["scans"].items():
        where = f"{root / 'manifest.json'}: scan {scan}"
        if entry.get("status") != "ok":
            problems.add(where, f"failed: {entry.get('reason')}")
            continue
        if entry.get("split") not in SPLITS:
            problems.add(where, f"split must be one of {', '.join(SPLITS)}, got {entry.get('split')!r}")
            continue
        files = scan_outputs(root, entry["split"], scan, depth=with_depth)
        present = set()  # outputs that exist and have a record: their content is checked too
        for key, path in files.items():
            listed.add(path)
            record = entry.get("outputs", {}).get(key)
            if record is None:
                problems.add(where, f"no output record for {key}")
            elif not path.is_file():
                problems.add(path, "missing (listed in the manifest)")
            else:
                present.add(key)
                if not record_matches(record, path, root):
                    problems.add(path, "size or sha256 differs from the manifest")
        if not set(files) - {"mcap"} <= present:
            continue
        counts = check_scan(problems, root, scan, entry, classes, depth=with_depth, deep=deep)
        for key, value in counts.items():
            if entry["counts"].get(key) != value:
                problems.add(where, f"counts.{key} is {entry['counts'].get(key)}, the tables hold {value}")
        if counts and "mcap" in present:
            check_mcap(problems, files["mcap"], counts["viewpoints"], depth=with_depth)
        if inputs:
            connectivity = root.resolve() / config["connectivity"] if config.get("connectivity") else None
            check_inputs(problems, root, scans_root, connectivity, scan, entry)
        if deep:
            check_images(problems, root, scans_root, scan, entry)
    on_disk = {p for t in ALL_TABLES for p in (root / t).glob("split=*/*.parquet")}
    on_disk |= set((root / MCAP_DIR).glob("*.mcap"))
    for path in sorted(on_disk - listed):
        problems.add(path, "not listed in the manifest (left over from another build?)")
    for path in build_temporaries(root):
        problems.add(path, f"stale temporary file ({path.stat().st_size} bytes) of a build that was killed while "
                     "writing; the next 'm3d2 build' into this folder removes it")
    return problems.lines


def add_arguments(p) -> None:
    p.add_argument("root", metavar="DIR", help="build folder written by 'm3d2 build'")
    p.add_argument("--inputs", action="store_true", help="also re-hash the source files (house, ply, conf, "
                   "connectivity, images) against the manifest")
    p.add_argument("--deep", action="store_true", help="also decode every source JPEG and stored depth PNG "
                   "(truncated or undecodable images; about 20 ms per 1280x1024 image)")
    p.add_argument("--scans-root", "--scans", dest="scans_root", metavar="DIR",
                   help="where the source scans are now (default: the --scans of the build, relative to DIR)")


def run(args) -> int:
    lines = validate_build(args.root, inputs=args.inputs, scans_root=args.scans_root, deep=args.deep)
    for line in lines:
        print(line)
    if lines:
        print(f"{len(lines)} problem(s) in {args.root}")
        return 1
    manifest = read_manifest(args.root)
    t = manifest["totals"]
    print(f"ok: {args.root}: {t['scans_ok']} scans, {t['viewpoints']} viewpoints, {t['boxes']} boxes, "
          f"{t['objects']} objects")
    return 0
