#!/usr/bin/env python3
"""Which steps of ``tools/demo.sh`` are complete, so that a rerun after an interruption continues.

    tools/demo_steps.py check DEMO KEY        # exit 2 with a message when DEMO was made with other parameters
    tools/demo_steps.py done DEMO STEP        # exit 0 when STEP is complete, 1 otherwise
    tools/demo_steps.py mark DEMO STEP        # record STEP as complete (after it succeeded)
    tools/demo_steps.py train-mode DEMO STEP RUN   # print fresh | resume | done for the detector run in RUN

A step is complete when its marker ``DEMO/.steps/STEP`` exists; the markers hold the demo parameters ``KEY``
(e.g. ``houses=10 seed=0 size=320x256``, written to ``DEMO/.steps/key``), so a demo folder made with other
parameters is refused instead of being mixed. The detector run is ``done`` when its step is marked, ``resume``
when ``RUN/last.pt`` exists (interrupted after a checkpoint: ``bsg train-det --resume`` continues it exactly) and
``fresh`` otherwise (a run folder without a checkpoint is moved aside to ``RUN.partial``). Only the standard
library, so it runs under any Python 3.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path


def steps_dir(demo: str | os.PathLike) -> Path:
    return Path(demo) / ".steps"


def check_key(demo: str | os.PathLike, key: str) -> str | None:
    """None when ``demo`` is new or was made with ``key``; else the message why it cannot be continued."""
    key = " ".join(key.split())
    path = steps_dir(demo) / "key"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        _write(path, key)
        return None
    old = path.read_text().strip()
    if old != key:
        return (f"{demo} holds a demo made with {old}, not {key}: run 'make clean' (or rm -rf {demo}) first, "
                "or choose another DEMO=folder")
    return None


def is_done(demo: str | os.PathLike, step: str) -> bool:
    return (steps_dir(demo) / step).is_file()


def mark(demo: str | os.PathLike, step: str) -> None:
    _write(steps_dir(demo) / step, "done")


def train_mode(demo: str | os.PathLike, step: str, run: str | os.PathLike) -> str:
    """``done``, ``resume`` or ``fresh`` for the detector run folder ``run`` (see the module docstring)."""
    run = Path(run)
    if is_done(demo, step):
        return "done"
    if (run / "last.pt").is_file():
        return "resume"
    if run.exists():  # killed before its first checkpoint: nothing to continue from
        partial = run.with_name(run.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        run.rename(partial)
    return "fresh"


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text + "\n")
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check")
    c.add_argument("demo")
    c.add_argument("key")
    for name in ("done", "mark"):
        s = sub.add_parser(name)
        s.add_argument("demo")
        s.add_argument("step")
    t = sub.add_parser("train-mode")
    t.add_argument("demo")
    t.add_argument("step")
    t.add_argument("run")
    args = p.parse_args(argv)
    if args.command == "check":
        problem = check_key(args.demo, args.key)
        if problem:
            print(f"demo: {problem}", file=sys.stderr)
            return 2
        return 0
    if args.command == "done":
        return 0 if is_done(args.demo, args.step) else 1
    if args.command == "mark":
        mark(args.demo, args.step)
        return 0
    print(train_mode(args.demo, args.step, args.run))
    return 0


if __name__ == "__main__":
    sys.exit(main())
