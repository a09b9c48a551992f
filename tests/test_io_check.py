"""``m3d2 check``: one line per malformed file, naming file, line and field; exit code 2."""

from __future__ import annotations

from m3d2.cli import main


def test_check_a_generated_world_is_clean(tiny_world, capsys):
    assert main(["check", str(tiny_world), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "0 malformed" in out and int(out.split()[1]) > 100


def test_check_unknown_file_is_an_error(tmp_path, capsys):
    f = tmp_path / "notes.txt"
    f.write_text("hello")
    assert main(["check", str(f)]) == 2
    assert "known raw file" in capsys.readouterr().err
