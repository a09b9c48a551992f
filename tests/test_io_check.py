"""``m3d2 check``: one line per malformed file, naming file, line and field; exit code 2."""

from __future__ import annotations

from pathlib import Path

from m3d2.cli import main

MALFORMED = Path(__file__).parent / "data" / "malformed"


def test_check_malformed_files_one_line_each(capsys):
    files = sorted(MALFORMED.iterdir())
    assert {f.suffix for f in files} >= {".house", ".ply", ".conf"}
    assert main(["check", *map(str, files), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == len(files)
    for line, f in zip(err, files):
        path, lineno, rest = line.split(":", 2)
        assert path == str(f) and lineno.isdigit() and "field '" in rest and "expected" in rest


def test_check_a_generated_world_is_clean(tiny_world, capsys):
    assert main(["check", str(tiny_world), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "0 malformed" in out and int(out.split()[1]) > 100


def test_check_unknown_file_is_an_error(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("hello")
    assert main(["check", str(f)]) == 2
    assert "known raw file" in capsys.readouterr().err
