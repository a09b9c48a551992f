"""A table's run records as one archive (bsg.experiments.records): the same bytes for the same records, folders
packed again replace their entries, restoring keeps what a table folder already holds, and a bad archive is one
clear error."""

from __future__ import annotations

import gzip
import io
import tarfile

import pytest

from bsg.cli import main as bsg_main
from bsg.experiments.records import RECORDS, pack, read_archive, unpack
from m3d2.errors import InputError


def _run(root, key, **files):
    folder = root / "runs" / key
    (folder / "eval").mkdir(parents=True)
    for name, text in files.items():
        (folder / name.replace("__", "/")).write_text(text)
    (folder / "best.pt").write_bytes(b"checkpoint")
    return f"runs/{key}"


def test_the_archive_keeps_records_without_checkpoints_and_is_the_same_bytes_each_time(tmp_path):
    table = tmp_path / "table"
    a = _run(table, "a", **{"run.json": "{}", "config.yaml": "x: 1\n", "eval__val_unseen.json": "{\"sr\": 0.5}"})
    b = _run(table, "b", **{"run.json": "{\"b\": 1}"})
    (table / "runs" / "a" / "tb").mkdir()
    (table / "runs" / "a" / "tb" / "events").write_text("not a record")
    first = pack(tmp_path / "docs", table, [b, a]).read_bytes()
    assert set(read_archive(tmp_path / "docs" / RECORDS)) == {
        "runs/a/config.yaml", "runs/a/eval/val_unseen.json", "runs/a/run.json", "runs/b/run.json"}  # fmt: skip
    (tmp_path / "docs" / RECORDS).unlink()
    (table / "runs" / "a" / "run.json").touch()  # another time stamp: the same bytes
    assert pack(tmp_path / "docs", table, [a, b]).read_bytes() == first
    with tarfile.open(tmp_path / "docs" / RECORDS) as tar:  # a plain tarball
        assert {m.mtime for m in tar.getmembers()} == {0}


def test_a_folder_packed_again_replaces_its_entries_and_keeps_the_others(tmp_path):
    table = tmp_path / "table"
    a = _run(table, "a", **{"run.json": "old", "eval__test.json": "gone"})
    b = _run(table, "b", **{"run.json": "b"})
    pack(tmp_path / "docs", table, [a, b])
    (table / "runs" / "a" / "eval" / "test.json").unlink()
    (table / "runs" / "a" / "run.json").write_text("new")
    members = read_archive(pack(tmp_path / "docs", table, [a]))
    assert members == {"runs/a/run.json": b"new", "runs/b/run.json": b"b"}


def test_restoring_writes_the_records_and_keeps_the_files_already_there(tmp_path):
    table = tmp_path / "table"
    a = _run(table, "a", **{"run.json": "recorded", "eval__val_unseen.json": "{}"})
    archive = pack(tmp_path / "docs", table, [a])
    out = tmp_path / "fresh"
    (out / "runs" / "a").mkdir(parents=True)
    (out / "runs" / "a" / "run.json").write_text("trained here")
    assert unpack(archive, out) == (1, 1)
    assert (out / "runs" / "a" / "run.json").read_text() == "trained here"
    assert (out / "runs" / "a" / "eval" / "val_unseen.json").read_text() == "{}"
    assert not list(out.rglob("*.tmp"))


def _tarball(path, names):
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        for name in names:
            info = tarfile.TarInfo(name)
            info.size = 1
            tar.addfile(info, io.BytesIO(b"x"))
    path.write_bytes(gzip.compress(buf.getvalue()))
    return path


def test_a_bad_archive_is_one_clear_error_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    escaping = _tarball(tmp_path / "escaping.tar.gz", ["runs/a/run.json", "../../etc/evil"])
    with pytest.raises(InputError, match=r"escaping.tar.gz: member '../../etc/evil' is not a relative path"):
        unpack(escaping, out)
    assert not out.exists()
    broken = tmp_path / RECORDS
    broken.write_bytes(b"not gzip")
    with pytest.raises(InputError, match=r"records.tar.gz: not a readable records.tar.gz .*expected a gzip tarball"):
        unpack(broken, out)
    with pytest.raises(InputError, match=r"--restore .*missing.tar.gz: no such file \(expected a records.tar.gz"):
        unpack(tmp_path / "missing.tar.gz", out)


def test_ablate_restore_of_a_bad_archive_exits_with_one_line(tmp_path, capsys):
    broken = tmp_path / RECORDS
    broken.write_bytes(b"not gzip")
    args = ["ablate", "--table", "components", "--dataset", "r2r", "--data", str(tmp_path / "world"), "--out",
            str(tmp_path / "out"), "--restore", str(broken)]  # fmt: skip
    assert bsg_main(args) == 2
    err = capsys.readouterr().err
    assert "records.tar.gz: not a readable records.tar.gz" in err and err.count("\n") == 1
