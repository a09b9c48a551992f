"""The malformed corpus (tests/data/malformed/): generated, and reported file by file by one ``m3d2 check`` run."""

from __future__ import annotations

import malformed_corpus as corpus

from m3d2.cli import main


def test_committed_corpus_is_what_the_generator_writes(tmp_path):
    corpus.write_corpus(tmp_path)
    for name in [*corpus.cases(), "expected.txt"]:
        assert (corpus.ROOT / name).read_bytes() == (tmp_path / name).read_bytes(), name


def test_one_check_run_reports_every_case_with_its_line(capsys):
    expected = (corpus.ROOT / "expected.txt").read_text(encoding="utf-8").splitlines()
    assert len(expected) == len(corpus.cases()) + len(corpus.HAND_WRITTEN) >= 29
    assert main(["check", str(corpus.ROOT), "--quiet"]) == 2
    captured = capsys.readouterr()
    prefix = f"{corpus.ROOT}/"
    got = [line.removeprefix(prefix) for line in captured.err.splitlines()]
    assert sorted(got) == sorted(expected)  # one line per file, exactly the expected message, nothing else
    assert f"checked {len(expected)} files: 0 ok, {len(expected)} malformed" in captured.out


def test_check_reports_a_reader_bug_and_goes_on(tmp_path, capsys, monkeypatch):
    from m3d2.io import check

    good = tmp_path / "scans.txt"
    good.write_text("aaaaaaaaaaa\n")
    sub = tmp_path / "b"
    sub.mkdir()
    (sub / "scans.txt").write_text("bbbbbbbbbbb\n")
    calls = []

    def flaky(path):
        calls.append(path)
        if len(calls) == 1:
            raise KeyError("boom")

    monkeypatch.setattr(check, "_readers", lambda: [("scans.txt", flaky)])
    assert main(["check", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(calls) == 2 and len(err) == 1 and "internal error (KeyError" in err[0]
