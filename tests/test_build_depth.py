"""``m3d2 build --with-depth``: the depth PNGs pass through byte for byte into the depth table and the MCAP."""

from __future__ import annotations

import json
import pickle
import shutil

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from build_fixtures import build, config_for, copy_world
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from m3d2.builder.depth import PARQUET_OPTIONS
from m3d2.cli import main
from m3d2.errors import InputError
from m3d2.io.images import depth_image_name, read_depth
from m3d2.shards import ShardReader
from m3d2.shards.fingerprint import file_record, sha256_bytes
from m3d2.shards.schema import CAMERAS, DEPTH, TABLES
from m3d2.shards.validate import validate_build


@pytest.fixture(scope="module")
def depth_built(build_world, tmp_path_factory):
    """The tiny world built with ``--with-depth`` (otherwise the config of the ``built`` fixture)."""
    out = tmp_path_factory.mktemp("depth_built") / "out"
    manifest = build(build_world, out, with_depth=True)
    assert manifest["complete"]
    return out


def _mcap_depth(path) -> dict[tuple[int, str], object]:
    """``{(log time, topic): (schema name, decoded message)}`` of the depth topics of an MCAP."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return {(m.log_time, c.topic): (s.name, proto) for s, c, m, proto in reader.iter_decoded_messages()
                if c.topic.endswith("/depth")}


def _depth_paths(reader: ShardReader, scan: str, viewpoint: str) -> list:
    return [reader.scans_root / scan / "undistorted_depth_images" / depth_image_name(viewpoint, 1, k)
            for k in range(6)]


def test_parquet_and_mcap_hold_the_source_pngs(depth_built):
    reader = ShardReader(depth_built)
    assert reader.has_depth
    scans = sorted({s for s, _ in reader.keys()})
    assert len(scans) == 3
    for scan in scans:
        keys = [k for k in reader.keys() if k[0] == scan]
        msgs = _mcap_depth(depth_built / "mcap" / f"{scan}.mcap")
        assert len(msgs) == 6 * len(keys)
        for i, (_, vp) in enumerate(keys):
            sample = reader.sample(scan, vp, images=False, depth=True)
            files = [p.read_bytes() for p in _depth_paths(reader, scan, vp)]
            assert list(sample.depth_png) == files  # every camera, byte for byte
            for k in range(6):
                schema, msg = msgs[(i * 1_000_000_000, f"/camera/i1_{k}/depth")]
                assert schema == "foxglove.CompressedImage" and msg.format == "png" and msg.frame_id == f"i1_{k}"
                assert msg.data == files[k]
    # the table is keyed like the cameras table and records where each PNG came from
    scan, vp = reader.keys()[0]
    split = reader.sample(scan, vp, images=False).split
    table = pq.read_table(depth_built / "depth" / f"split={split}" / f"{scan}.parquet")
    cams = pq.read_table(depth_built / "cameras" / f"split={split}" / f"{scan}.parquet")
    assert table.schema.equals(DEPTH)
    assert table.select(["scan", "viewpoint", "camera"]).equals(cams.select(["scan", "viewpoint", "camera"]))
    assert table["image"].to_pylist() == [p.replace("undistorted_color_images/", "undistorted_depth_images/")
                                          .replace("_i1_", "_d1_").replace(".jpg", ".png")
                                          for p in cams["image"].to_pylist()]
    assert table["image_bytes"].to_pylist() == [len(b) for b in table["png"].to_pylist()]
    assert pq.ParquetFile(depth_built / "depth" / f"split={split}" / f"{scan}.parquet").num_row_groups == len(
        [k for k in reader.keys() if k[0] == scan])


def test_decoded_depth_is_the_file_over_4000(depth_built):
    reader = pickle.loads(pickle.dumps(ShardReader(depth_built)))  # DataLoader workers get a pickled reader
    for scan, vp in reader.keys()[:3]:
        depth = reader.sample(scan, vp, images=False, depth=True).depth_metres()
        W, H = reader.image_sizes(scan, vp)[0]
        assert depth.shape == (6, H, W) and depth.dtype == np.float32
        for k, path in enumerate(_depth_paths(reader, scan, vp)):
            units = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            assert units.dtype == np.uint16
            np.testing.assert_array_equal(depth[k], units.astype(np.float32) / np.float32(4000))
            np.testing.assert_array_equal(depth[k], read_depth(path))
        assert (depth > 0).any()
        np.testing.assert_array_equal(reader.depth_metres(scan, vp), depth)


def test_build_without_the_flag_is_unchanged(built, depth_built):
    manifest = json.loads((built / "manifest.json").read_text())
    assert "with_depth" not in manifest["config"] and not (built / "depth").exists()
    assert json.loads((depth_built / "manifest.json").read_text())["config"]["with_depth"] is True
    for entry in manifest["scans"].values():
        assert "depth" not in entry["outputs"] and "depth_images" not in entry["inputs"]
    for path in sorted(built.glob("*/split=*/*.parquet")):
        # the four tables do not depend on the flag: depth only adds the companion table
        assert path.read_bytes() == (depth_built / path.relative_to(built)).read_bytes()
    assert {p.relative_to(built).parts[0] for p in built.glob("*/split=*/*.parquet")} == set(TABLES)
    assert pq.read_schema(next((built / "cameras").glob("*/*.parquet"))).equals(CAMERAS, check_metadata=False)
    for mcap in sorted((built / "mcap").glob("*.mcap")):
        assert _mcap_depth(mcap) == {}
    reader = ShardReader(built)
    assert not reader.has_depth
    scan, vp = reader.keys()[0]
    assert reader.sample(scan, vp, images=False).depth_png is None
    with pytest.raises(InputError, match="made without --with-depth"):
        reader.sample(scan, vp, depth=True)
    with pytest.raises(InputError, match="holds no depth"):
        reader.sample(scan, vp, images=False).depth_metres()


def _copy_build(source, out, world, with_depth: bool):
    """A private copy of a build of ``world`` (its manifest's folders made absolute: the copy lives elsewhere)."""
    shutil.copytree(source, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"] = config_for(world, with_depth=with_depth).to_dict()
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return out


def _files(out) -> dict:
    return {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}


def test_resume_with_another_flag_is_refused(built, depth_built, build_world, tmp_path, capsys):
    scans = ["--scans", str(build_world / "v1" / "scans"), "--quiet", "--workers", "1"]
    for source, had_depth in ((built, False), (depth_built, True)):
        out = _copy_build(source, tmp_path / f"depth_{had_depth}", build_world, had_depth)
        before = _files(out)
        flag = [] if had_depth else ["--with-depth"]
        assert main(["build", *scans, "--out", str(out), *flag]) == 2
        err = capsys.readouterr().err.strip()
        word = "with" if had_depth else "without"
        assert len(err.splitlines()) == 1 and f"holds a build made {word} --with-depth; rerun {word}" in err
        assert _files(out) == before  # nothing touched
    # the same flag resumes: every scan is up to date (its depth PNGs re-hashed against the manifest)
    assert main(["build", *scans, "--out", str(tmp_path / "depth_True"), "--with-depth"]) == 0
    assert "0 scans built, 3 up to date" in capsys.readouterr().out


def test_missing_and_malformed_depth_files(built, build_world, tmp_path):
    world = copy_world(build_world, tmp_path / "world")
    reader = ShardReader(built)
    (scan_a, vp_a), (scan_b, vp_b) = reader.keys()[0], next(k for k in reader.keys() if k[0] != reader.keys()[0][0])
    missing = world / "v1" / "scans" / scan_a / "undistorted_depth_images" / depth_image_name(vp_a, 1, 2)
    missing.unlink()
    eight_bit = world / "v1" / "scans" / scan_b / "undistorted_depth_images" / depth_image_name(vp_b, 1, 0)
    shape = cv2.imread(str(eight_bit), cv2.IMREAD_UNCHANGED).shape
    eight_bit.write_bytes(cv2.imencode(".png", np.zeros(shape, dtype=np.uint8))[1].tobytes())

    manifest = build(world, tmp_path / "with", with_depth=True)
    scans = manifest["scans"]
    assert scans[scan_a]["status"] == "failed" and scans[scan_b]["status"] == "failed"
    assert scans[scan_a]["reason"] == (f"{missing}: field 'file': expected an existing depth image (--with-depth), "
                                       "got 'missing'")
    assert scans[scan_b]["reason"].startswith(f"{eight_bit}: field 'depth image': expected a single-channel 16-bit PNG")
    assert "bit depth 8" in scans[scan_b]["reason"]
    assert not list((tmp_path / "with").glob(f"*/*/{scan_a}.parquet"))  # a failed scan leaves no outputs
    assert sum(e["status"] == "ok" for e in scans.values()) == 1
    # without the flag the depth files are not read at all
    assert build(world, tmp_path / "without")["complete"]


def _rewrite_depth(out, scan: str, fn):
    """Rewrite a scan's depth table through ``fn`` (one row group per viewpoint, as the build writes it) and its
    manifest record, so that only the content checks can find the damage."""
    manifest = json.loads((out / "manifest.json").read_text())
    entry = manifest["scans"][scan]
    path = out / entry["outputs"]["depth"]["path"]
    pq.write_table(fn(pq.read_table(path)), path, row_group_size=6, **PARQUET_OPTIONS)
    entry["outputs"]["depth"] = file_record(path, out)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return path


def _set_png(table: pa.Table, row: int, png: bytes, update_record: bool) -> pa.Table:
    pngs = table["png"].to_pylist()
    pngs[row] = png
    table = table.set_column(table.schema.get_field_index("png"), DEPTH.field("png"), pa.array(pngs, pa.binary()))
    if update_record:
        for name, value in (("image_bytes", len(png)), ("image_sha256", sha256_bytes(png))):
            values = table[name].to_pylist()
            values[row] = value
            table = table.set_column(table.schema.get_field_index(name), DEPTH.field(name),
                                     pa.array(values, DEPTH.field(name).type))
    return table


def test_validate_passes_and_reports_corrupted_depth(depth_built, tmp_path, capsys):
    assert validate_build(depth_built, inputs=True, deep=True) == []
    assert main(["validate", str(depth_built), "--deep"]) == 0
    assert capsys.readouterr().out.startswith("ok: ")

    out = tmp_path / "out"
    shutil.copytree(depth_built, out)
    manifest = json.loads((out / "manifest.json").read_text())
    (scan_a, _), (scan_b, _) = sorted(manifest["scans"].items())[:2]
    original = pq.read_table(next(out.glob(f"depth/*/{scan_a}.parquet")))["png"][1].as_py()
    mid = len(original) // 2
    flipped = original[:mid] + bytes([original[mid] ^ 0xFF]) + original[mid + 1:]
    path_a = _rewrite_depth(out, scan_a, lambda t: _set_png(t, 1, flipped, update_record=False))
    truncated = original[: len(original) // 2]
    path_b = _rewrite_depth(out, scan_b, lambda t: _set_png(t, 3, truncated, update_record=True))
    lines = validate_build(out)
    assert f"{path_a}: rows 1: png bytes differ from image_bytes / image_sha256 (a corrupted entry)" in lines
    assert any(line.startswith(f"{path_b}: rows 3: field 'PNG") for line in lines), lines
    assert len(lines) == 2, lines
    assert main(["validate", str(out)]) == 1

    next(out.glob(f"depth/*/{scan_a}.parquet")).unlink()
    assert f"{path_a}: missing (listed in the manifest)" in validate_build(out)
