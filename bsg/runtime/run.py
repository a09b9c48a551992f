"""A run folder: the source revision, ``run.json``, ``log.jsonl`` + TensorBoard (main process only).

A run folder holds ``config.yaml`` (resolved config), ``run.json`` (git revision, world size, device, precision,
sizes, and at the end how the run stopped), ``log.jsonl`` (one JSON object per logged step and per validation),
``tb/`` (TensorBoard), ``last.pt`` and ``best.pt``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

from m3d2.io.atomic import write_text_atomic


def bar_interval() -> float:
    """tqdm's ``mininterval``: live on a terminal, a line a minute when stderr goes to a log file."""
    return 0.1 if sys.stderr.isatty() else 60.0


def git_revision() -> str:
    """``git rev-parse HEAD`` of the source tree (``+dirty`` with local changes), or ``unknown``."""
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


@contextlib.contextmanager
def removed_on_failure(out: str | os.PathLike) -> Iterator[None]:
    """A run that fails before it has a checkpoint (``last.pt``) removes what it created in ``out``, the folder too
    when it made it, so that no stub run (config, run.json, an empty log) is left to mislead a rerun; a run with a
    checkpoint keeps everything (``--resume`` continues it). Only the main process removes (it alone writes)."""
    out = Path(out)
    before = set(out.iterdir()) if out.is_dir() else None
    try:
        yield
    except BaseException:
        if int(os.environ.get("RANK", "0")) == 0 and out.is_dir() and not (out / "last.pt").exists():
            for p in set(out.iterdir()) - (before or set()):
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
            if before is None:
                with contextlib.suppress(OSError):
                    out.rmdir()
        raise


def provenance_path(path, out) -> str:
    """An input's path as the metadata of the output folder ``out`` records it: relative to ``out`` (POSIX
    separators), never absolute, so that the output keeps no path of this machine and the record stays right when
    the two move together."""
    return Path(os.path.relpath(os.path.abspath(path), os.path.abspath(out))).as_posix()


def write_json(path: Path, data: dict) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def write_table_files(result: dict, out, markdown, plot) -> list[Path]:
    """An ablation table's outputs in ``out``: ``<name>.json`` (``result``), ``<name>.md`` (``markdown(result)``)
    and ``<name>.png`` (``plot(result, path)``); ``<name>`` is ``result["table"]`` for the selection split
    (``val_unseen``, or no split) and ``<table>-<split>`` for any other, so that scoring a table on ``test`` never
    overwrites the table it was selected on. Every file is written under a temporary name, then renamed; returns the
    three paths. ``result["instruction_mode"]`` other than ``given`` (the vision-only probe) adds ``-<mode>``, a
    ``result["tag"]`` ``-<tag>``."""
    out, split = Path(out), result.get("split", "val_unseen")
    name = result["table"] if split == "val_unseen" else f"{result['table']}-{split}"
    if result.get("instruction_mode", "given") != "given":
        name += f"-{result['instruction_mode']}"
    if result.get("tag"):  # e.g. a detector table scored with test-time augmentation
        name += f"-{result['tag']}"
    paths = [out / f"{name}.json", out / f"{name}.md", out / f"{name}.png"]
    write_json(paths[0], result)
    write_text_atomic(paths[1], markdown(result))
    tmp = paths[2].with_name(f".{paths[2].name}.tmp")
    plot(result, tmp)
    os.replace(tmp, paths[2])
    return paths


def update_json(path: Path, **fields) -> None:
    """Merge ``fields`` into the JSON object at ``path`` (created when missing), atomically."""
    data = json.loads(path.read_text()) if path.exists() else {}
    data.update(fields)
    write_json(path, data)


class RunLog:
    """``log.jsonl`` + TensorBoard, written by the main process only."""

    def __init__(self, out: Path, enabled: bool, resume_step: int | None):
        self.enabled, self.path = enabled, out / "log.jsonl"
        self.tb = None
        if not enabled:
            return
        if resume_step is None:
            write_text_atomic(self.path, "")
        elif self.path.exists():  # drop what was logged after the checkpoint we resume from
            lines = [ln for ln in self.path.read_text().splitlines() if ln and json.loads(ln)["step"] <= resume_step]
            write_text_atomic(self.path, "".join(ln + "\n" for ln in lines))
        from torch.utils.tensorboard import SummaryWriter

        self.tb = SummaryWriter(str(out / "tb"), purge_step=resume_step)

    def write(self, record: dict) -> None:
        if not self.enabled:
            return
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")
        for k, v in record.items():
            if k != "step" and isinstance(v, float):
                self.tb.add_scalar(k if "/" in k else f"train/{k}", v, record["step"])
        self.tb.flush()

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
