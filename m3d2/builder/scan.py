"""The per-scan task of ``m3d2 build``: boxes, visibility, Parquet tables and MCAP of one scan (and, with
``--with-depth``, its depth table and depth topics: :mod:`m3d2.builder.depth`).

:func:`run_scan` is what the executors (process pool, Ray) run: it holds one scan in memory, writes that scan's
output files atomically and returns its manifest entry (it never raises for bad data; a failed scan comes back
with ``status: failed`` and a one-line reason, and its outputs are removed). A scan whose previous entry still
matches its inputs, its outputs and the build config is not rebuilt.
"""

from __future__ import annotations

import contextlib
import traceback
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from tqdm import tqdm

from m3d2.annotations import load_classes
from m3d2.builder.boxes import ObjectBoxes, object_boxes
from m3d2.builder.depth import DepthTable, depth_table_writer, read_depth_png
from m3d2.builder.mcap_scan import ScanMcapWriter
from m3d2.builder.resume import is_up_to_date, remove_outputs
from m3d2.builder.tables import boxes_table, cameras_table, objects_table, parquet_bytes, viewpoints_table
from m3d2.builder.task import ScanTask, connectivity_path, input_files
from m3d2.builder.viewpoints import ScanViewpoints, scan_viewpoints
from m3d2.builder.visibility import MeshRaycaster, centre_visibility
from m3d2.errors import FormatError
from m3d2.io.atomic import atomic_write, write_bytes_atomic
from m3d2.io.conf import read_conf
from m3d2.io.connectivity import read_connectivity
from m3d2.io.house import House, read_house
from m3d2.io.images import image_header, verify_jpeg
from m3d2.io.layout import ScanPaths
from m3d2.io.ply import HouseMesh, read_house_ply
from m3d2.shards.fingerprint import HashingStream, bytes_record, file_record, images_record, sha256_bytes
from m3d2.shards.schema import scan_outputs

_INPUT_KINDS = {"house": ".house file", "ply": "house mesh .ply", "conf": "camera .conf file",
                "connectivity": "connectivity file"}


def _check_exists(files: dict[str, tuple[Path, Path]]) -> None:
    for name, (path, _) in files.items():
        if not path.is_file():
            raise FormatError(path, None, "file", f"an existing {_INPUT_KINDS[name]}", "missing")


def read_jpeg(path: Path, size: tuple[int, int], verify: bool = False) -> bytes:
    """The bytes of a JPEG whose header says it is ``size`` = (width, height); FormatError otherwise.
    Only the header is parsed unless ``verify``: then the whole image is decoded (:func:`verify_jpeg`, about
    20 ms per 1280x1024 image), so a truncated or undecodable JPEG fails the build instead of training."""
    try:
        data = path.read_bytes()
    except FileNotFoundError as e:
        raise FormatError(path, None, "file", "an existing colour image", "missing") from e
    if verify:
        verify_jpeg(path, data, size)
        return data
    fmt, got = image_header(path, data)
    if fmt != "JPEG":
        raise FormatError(path, None, "colour image", "a JPEG file", fmt)
    if tuple(got) != tuple(size):
        raise FormatError(path, None, "image size", f"{size[0]}x{size[1]} (the .house I line)", f"{got[0]}x{got[1]}")
    return data


def check_mesh_objects(house: House, mesh: HouseMesh, ply_path: Path, house_path: Path) -> None:
    """Every face ``segment_id`` is -1 or an O index of the house: a face naming no object is the mesh's fault."""
    seg, n = mesh.segment_id, len(house.objects)
    bad = (seg < -1) | (seg >= n)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise FormatError(ply_path, None, f"face {row} segment_id", f"-1 or an O index of {house_path.name} "
                          f"(0..{n - 1})", int(seg[row]))


def verify_scan_images(task: ScanTask) -> None:
    """Decode every image of a scan's previous build (what ``--verify-images`` does for a reused scan)."""
    outputs = scan_outputs(task.out, task.split, task.scan, depth=task.config.with_depth)
    cameras = pq.read_table(outputs["cameras"], columns=["image", "width", "height"]).to_pydict()
    for image, w, h in zip(cameras["image"], cameras["width"], cameras["height"]):
        read_jpeg(Path(task.config.scans) / image, (w, h), verify=True)
    if task.config.with_depth:
        depth = pq.read_table(outputs["depth"], columns=["image"]).to_pydict()
        for image, w, h in zip(depth["image"], cameras["width"], cameras["height"]):
            read_depth_png(Path(task.config.scans) / image, (w, h), verify=True)


def annotate(objects: ObjectBoxes, vps: ScanViewpoints, raycaster: MeshRaycaster,
             max_distance: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(V, M) visibility bitmasks and the (V, M) mask of annotated (viewpoint, object) pairs."""
    visible = centre_visibility(raycaster, vps.K, vps.cam2world, vps.sizes, objects.boxes[:, :3],
                                objects.object_ids)
    annotated = visible != 0
    if max_distance is not None:
        distance = np.linalg.norm(objects.boxes[None, :, :3] - vps.positions[:, None], axis=2)
        annotated &= distance <= max_distance
    return visible, annotated


def write_mcap(path: Path, scans_root: Path, objects: ObjectBoxes, vps: ScanViewpoints, visible: np.ndarray,
               annotated: np.ndarray, progress: bool = False, verify: bool = False,
               depth: DepthTable | None = None) -> tuple[dict, list[str], list[int]]:
    """Stream the scan's MCAP to ``path`` (atomically), reading each viewpoint's six JPEGs once (and, when
    ``depth`` is given, its six depth PNGs, which go both to the MCAP and to ``depth``). Returns the MCAP's
    (bytes, sha256) and the sha256 digests and sizes of the images in cameras-table order."""
    digests, sizes = [], []
    with atomic_write(path, "wb") as f:
        stream = HashingStream(f)
        writer = ScanMcapWriter(stream)
        writer.write_objects(objects.boxes, objects.class_ids, objects.object_ids)
        for v in tqdm(range(len(vps)), desc=f"{path.stem} viewpoints", leave=False, disable=not progress):
            jpegs = [read_jpeg(scans_root / im, tuple(vps.sizes[v, k]), verify) for k, im in enumerate(vps.images[v])]
            digests += [sha256_bytes(j) for j in jpegs]
            sizes += [len(j) for j in jpegs]
            pngs = None
            if depth is not None:
                pngs = [read_depth_png(scans_root / d, tuple(vps.sizes[v, k]), verify)
                        for k, d in enumerate(vps.depth_images[v])]
                depth.write_viewpoint(v, pngs)
            m = np.flatnonzero(annotated[v])
            ego = objects.boxes[m].copy()
            ego[:, :3] -= vps.positions[v]
            writer.write_viewpoint(v, vps.positions[v], vps.K[v], vps.cam2ego[v], vps.sizes[v], jpegs, ego,
                                   objects.class_ids[m], objects.object_ids[m], visible[v, m], depth_pngs=pngs)
        writer.finish()
    return {"bytes": stream.size, "sha256": stream.hash.hexdigest()}, digests, sizes


def build_scan(task: ScanTask) -> dict:
    """Build one scan (see the module docstring) and return its manifest entry; FormatError on bad inputs."""
    cfg, scan = task.config, task.scan
    paths = ScanPaths(Path(cfg.scans), scan)
    files = input_files(cfg, scan)
    _check_exists(files)
    inputs = {k: file_record(p, root) for k, (p, root) in files.items()}  # before reading: what was used
    conn = connectivity_path(cfg, scan)
    nodes = read_connectivity(conn) if conn is not None else None
    house, mesh, conf = read_house(paths.house), read_house_ply(paths.ply), read_conf(paths.conf)
    check_mesh_objects(house, mesh, paths.ply, paths.house)
    objects = object_boxes(house, mesh, cfg.box_source, cfg.min_vertices, cfg.min_extent)
    vps = scan_viewpoints(paths, house, conf, nodes, conn)
    raycaster = MeshRaycaster(mesh.vertices, mesh.faces, mesh.segment_id)
    del mesh
    visible, annotated = annotate(objects, vps, raycaster, cfg.max_distance)
    del raycaster

    outputs = scan_outputs(task.out, task.split, scan, depth=cfg.with_depth)
    with contextlib.ExitStack() as stack:
        depth = stack.enter_context(depth_table_writer(outputs["depth"], scan, vps)) if cfg.with_depth else None
        mcap, digests, sizes = write_mcap(outputs["mcap"], Path(cfg.scans), objects, vps, visible, annotated,
                                          task.progress, task.verify_images, depth)
    records = {"mcap": {"path": outputs["mcap"].relative_to(task.out).as_posix(), **mcap}}
    if depth is not None:
        records["depth"] = depth.record(outputs["depth"], task.out)
        inputs["depth_images"] = images_record(depth.digests, depth.sizes)
    num_boxes = annotated.sum(axis=1)
    tables = {
        "viewpoints": viewpoints_table(scan, vps, num_boxes),
        "cameras": cameras_table(scan, vps, sizes, digests),
        "boxes": boxes_table(scan, vps, objects, visible, annotated),
        "objects": objects_table(scan, objects),
    }
    for name, table in tables.items():
        data = parquet_bytes(table)
        write_bytes_atomic(outputs[name], data)
        records[name] = bytes_record(data, outputs[name], task.out)
    remove_outputs(task.out, scan, keep_split=task.split)

    inputs["images"] = images_record(digests, sizes)
    names = [c.name for c in load_classes()]
    per_class = Counter(objects.class_ids[np.nonzero(annotated)[1]].tolist())
    return {
        "status": "ok",
        "split": task.split,
        "inputs": inputs,
        "outputs": {k: records[k] for k in outputs},
        "counts": {
            "viewpoints": len(vps),
            "viewpoints_with_boxes": int((num_boxes > 0).sum()),
            "boxes": int(num_boxes.sum()),
            "objects": len(objects),
            "boxes_per_class": {names[c]: per_class[c] for c in sorted(per_class)},
        },
        "skipped": objects.skipped,
        "non_target": objects.non_target,
    }


def run_scan(task: ScanTask) -> tuple[str, dict, bool]:
    """``(scan, manifest entry, reused)``; any exception becomes a failed entry with a one-line reason."""
    try:
        if is_up_to_date(task):
            if task.verify_images:
                verify_scan_images(task)
            return task.scan, task.previous, True
        return task.scan, build_scan(task), False
    except Exception as e:  # a bad scan must not stop the others; the reason goes to the manifest
        remove_outputs(task.out, task.scan)
        reason = str(e) if isinstance(e, FormatError) else f"{type(e).__name__}: {e}"
        last = traceback.extract_tb(e.__traceback__)[-1]
        detail = "" if isinstance(e, FormatError) else f" (at {Path(last.filename).name}:{last.lineno})"
        return task.scan, {"status": "failed", "split": task.split, "reason": reason.splitlines()[0] + detail}, False
