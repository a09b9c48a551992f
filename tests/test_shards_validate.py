"""``m3d2 validate``: a clean build passes; each kind of damage is reported on its own line."""

from __future__ import annotations

import json
import shutil

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from m3d2.builder.tables import parquet_bytes
from m3d2.cli import main
from m3d2.shards.fingerprint import file_record
from m3d2.shards.validate import validate_build


@pytest.fixture()
def damaged(built, tmp_path):
    """A private copy of the build, and a helper that rewrites one of its tables and its manifest record."""
    out = tmp_path / "out"
    shutil.copytree(built, out)
    manifest = json.loads((out / "manifest.json").read_text())
    scan, entry = sorted(manifest["scans"].items())[0]

    def rewrite(table: str, fn, keep_record: bool = False):
        path = out / entry["outputs"][table]["path"]
        path.write_bytes(parquet_bytes(fn(pq.read_table(path))))
        if not keep_record:
            entry["outputs"][table] = file_record(path, out)
            (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        return path

    return out, scan, entry, rewrite


def test_clean_build_passes(built, capsys):
    assert validate_build(built, inputs=True) == []
    assert main(["validate", str(built)]) == 0
    assert capsys.readouterr().out.startswith("ok: ")


def _set(table: pa.Table, name: str, values) -> pa.Table:
    i = table.schema.get_field_index(name)
    return table.set_column(i, table.schema.field(i), pa.array(values, type=table.schema.field(i).type))


def test_content_problems(damaged):
    out, scan, entry, rewrite = damaged
    rewrite("boxes", lambda t: _set(t, "dy", [t["dx"][0].as_py() + 1] + t["dy"].to_pylist()[1:]))
    rewrite("cameras", lambda t: t.slice(1))
    rewrite("objects", lambda t: _set(t, "class_name", ["sofa" if t["class_name"][0].as_py() != "sofa" else "bed"]
                                      + t["class_name"].to_pylist()[1:]))
    lines = validate_build(out)
    text = "\n".join(lines)
    assert "rows 0: not canonical (dx < dy)" in text
    assert "ego box differs from the object's world box" in text
    assert "expected cameras 0..5 of each" in text
    assert "class_name / class_id not a pair" in text
    assert all(scan in line for line in lines)


def test_file_problems(damaged, capsys):
    out, scan, entry, rewrite = damaged
    path = rewrite("boxes", lambda t: t.slice(1), keep_record=True)  # checksum no longer matches
    (out / "mcap" / f"{scan}.mcap").unlink()
    stray = out / "objects" / "split=train" / "zzzzzzzzzzz.parquet"
    stray.write_bytes(b"")
    text = "\n".join(validate_build(out))
    assert f"{path}: size or sha256 differs from the manifest" in text
    assert "num_boxes differs" in text  # content checks still run on the changed file
    assert f"{scan}.mcap: missing" in text
    assert f"{stray}: not listed in the manifest" in text
    assert main(["validate", str(out)]) == 1
    assert "problem(s)" in capsys.readouterr().out


def test_inputs_and_failed_scans(damaged, build_world, tmp_path):
    out, scan, entry, _ = damaged
    world = tmp_path / "world"
    shutil.copytree(build_world, world)
    cams = pq.read_table(out / entry["outputs"]["cameras"]["path"])
    image = world / "v1" / "scans" / cams["image"][0].as_py()
    image.write_bytes(image.read_bytes() + b"\0")
    lines = validate_build(out, inputs=True, scans_root=world / "v1" / "scans")
    assert lines == [f"{image}: source image missing or changed since the build"]
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["scans"][scan] = {"status": "failed", "split": entry["split"], "reason": "boom"}
    (out / "manifest.json").write_text(json.dumps(manifest))
    text = "\n".join(validate_build(out))
    assert f"scan {scan}: failed: boom" in text and "not listed in the manifest" in text


def test_not_a_build(tmp_path):
    lines = validate_build(tmp_path)
    assert len(lines) == 1 and "manifest.json" in lines[0] and "missing" in lines[0]
