"""The documentation stays navigable and small: every relative link and image of every markdown file resolves, the
top README is an introduction (at most 250 lines) and ``docs/`` holds at most 5 MB.

Markdown files are found by walking the checkout (tracked and untracked alike), skipping hidden folders (``.git``,
``.venv``, caches), ``__pycache__`` / ``*.egg-info`` and the top-level output folders that ``.gitignore`` names
(``demo``, ``demo_*``, ``out``, ``build``, ``dist``). A link is ``[text](target)`` or ``![alt](target)`` outside
code; ``http(s)://`` and ``mailto:`` targets and pure ``#anchor`` links are not checked, and a ``#anchor`` suffix is
dropped before the target is looked up relative to the markdown file's folder.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 250
DOCS_MAX_BYTES = 5_000_000  # docs/ at most 5 MB, both as the files' sizes and as the disk they take (du)
DOCS_MAX_FILES = 400  # run records go into one records.tar.gz per table, not a file each

TOP_LEVEL_OUTPUTS = re.compile(r"^(demo|demo_.*|out|build|dist)$")
FENCE = re.compile(r"^\s*(```|~~~)")
CODE_SPAN = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
EXTERNAL = ("http://", "https://", "mailto:")


def markdown_files(root: Path) -> list[Path]:
    found = []
    for folder, dirs, files in os.walk(root):
        top = Path(folder) == root
        dirs[:] = sorted(
            d
            for d in dirs
            if not d.startswith(".")
            and d != "__pycache__"
            and not d.endswith(".egg-info")
            and not (top and TOP_LEVEL_OUTPUTS.match(d))
        )
        found += [Path(folder) / f for f in sorted(files) if f.endswith(".md")]
    return found


def link_targets(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every link and image outside fenced code blocks and code spans."""
    targets, fenced = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            targets += [(number, m.group(1)) for m in LINK.finditer(CODE_SPAN.sub("", line))]
    return targets


def broken_links(root: Path) -> list[str]:
    broken = []
    for md in markdown_files(root):
        for number, target in link_targets(md.read_text(encoding="utf-8")):
            path = unquote(target.split("#", 1)[0])
            if target.startswith(EXTERNAL) or not path:
                continue
            if not (md.parent / path).exists():
                broken.append(f"{md.relative_to(root)}:{number}: {target}")
    return broken


def test_every_relative_link_of_the_markdown_files_resolves():
    assert (ROOT / "README.md") in markdown_files(ROOT)
    assert broken_links(ROOT) == []


def test_the_check_finds_a_broken_link_and_ignores_what_is_not_a_file_link(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "x.png").write_bytes(b"")
    (tmp_path / "demo").mkdir()  # a demo output folder is not documentation
    (tmp_path / "demo" / "notes.md").write_text("[gone](nowhere.md)\n")
    (tmp_path / "README.md").write_text(
        "![pic](docs/x.png) [folder](docs/) [anchor](#top) [web](https://example.org/a.md) [mail](mailto:a@b.c)\n"
        "[with anchor](docs/x.png#part) `[in code](missing.md)`\n```\n[in a fence](missing.md)\n```\n"
        "[broken](docs/missing.md) ![broken image](../elsewhere.png)\n"
    )
    assert broken_links(tmp_path) == ["README.md:6: docs/missing.md", "README.md:6: ../elsewhere.png"]


def test_the_readme_is_an_introduction():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines; move reference text to a package README"


def test_docs_stay_small():
    sizes = {p: p.stat().st_size for p in (ROOT / "docs").rglob("*") if p.is_file()}
    total = sum(sizes.values())
    largest = sorted(sizes, key=sizes.get, reverse=True)[:5]
    assert total <= DOCS_MAX_BYTES, f"docs/ holds {total} bytes; largest: " + ", ".join(
        f"{p.relative_to(ROOT)} ({sizes[p]})" for p in largest
    )
    assert len(sizes) <= DOCS_MAX_FILES, f"docs/ holds {len(sizes)} files; pack run records (bsg ablate --export)"
    entries = [ROOT / "docs", *(ROOT / "docs").rglob("*")]
    used = sum(p.lstat().st_blocks * 512 for p in entries)  # what du counts: whole blocks, folders included
    assert used <= DOCS_MAX_BYTES, f"docs/ takes {used} bytes of disk in {len(entries)} files and folders"
