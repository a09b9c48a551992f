"""Resuming a build: is a scan's previous manifest entry still valid, and removing a scan's stale outputs."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq

from m3d2.builder.task import ScanTask, input_files
from m3d2.shards.fingerprint import images_fingerprint, record_matches
from m3d2.shards.schema import ALL_TABLES, mcap_file, scan_outputs


def is_up_to_date(task: ScanTask) -> bool:
    """Whether ``task.previous`` is an ok entry of the same split whose output files and input files all still
    match their records (sizes first, then checksums; the images are the ones of the previous cameras table, the
    depth PNGs of a ``with_depth`` build those of its depth table)."""
    prev = task.previous
    if not prev or prev.get("status") != "ok" or prev.get("split") != task.split:
        return False
    with_depth = task.config.with_depth
    outputs = scan_outputs(task.out, task.split, task.scan, depth=with_depth)
    if set(prev.get("outputs", {})) != set(outputs):
        return False
    if not all(record_matches(prev["outputs"][k], p, task.out) for k, p in outputs.items()):
        return False
    files = input_files(task.config, task.scan)
    if set(prev.get("inputs", {})) != set(files) | {"images"} | ({"depth_images"} if with_depth else set()):
        return False
    if not all(record_matches(prev["inputs"][k], p, root) for k, (p, root) in files.items()):
        return False
    cameras = pq.read_table(outputs["cameras"], columns=["image"])["image"].to_pylist()
    if images_fingerprint([Path(task.config.scans) / im for im in cameras]) != prev["inputs"]["images"]:
        return False
    if not with_depth:
        return True
    depth = pq.read_table(outputs["depth"], columns=["image"])["image"].to_pylist()
    return images_fingerprint([Path(task.config.scans) / im for im in depth]) == prev["inputs"]["depth_images"]


def remove_outputs(out: str | Path, scan: str, keep_split: str | None = None) -> None:
    """Delete the scan's table files in every split folder but ``keep_split``, and its MCAP when ``keep_split``
    is None (a failed scan leaves no outputs; a scan that moved to another split leaves none behind)."""
    out = Path(out)
    for table in ALL_TABLES:
        for f in (out / table).glob(f"split=*/{scan}.parquet"):
            if keep_split is None or f.parent.name != f"split={keep_split}":
                f.unlink()
    if keep_split is None:
        mcap_file(out, scan).unlink(missing_ok=True)
