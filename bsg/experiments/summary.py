"""Rows of several navigator tables side by side, on every split they were scored on: the headline table.

Per row: its seeds, each seed's steps and selected step, the mean ± sample std of each metric on the table's split
(``<table>.json``, val_unseen) and on test (``<table>-test.json`` beside it, once scored), and the ratio of its
mean SR to the forward baseline's on each split (``forward``: split -> ``bsg eval-nav`` metrics). ``pair`` (A, B)
adds A's mean minus B's on each split against their pooled standard deviation: whether a margin is larger than
the spread of the seeds. ``tools/nav_summary.py`` is the command.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from bsg.experiments.plan import LABELS
from m3d2.errors import InputError

EXPECTED = "expected a <table>.json of 'bsg ablate'"


def load_table(item: str) -> tuple[dict, str]:
    """(the table, the row prefix) of ``PATH`` or ``PATH=PREFIX`` (rows then named ``PREFIX: row``)."""
    path, _, prefix = item.partition("=")
    try:
        result = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: not a readable table JSON ({e}; {EXPECTED})") from e
    if not isinstance(result, dict) or not isinstance(result.get("rows"), list):
        raise InputError(f"{path}: no 'rows' ({EXPECTED})")
    return result, (f"{prefix.rstrip(': ')}: " if prefix else "")


def scored_splits(item: str) -> tuple[dict[str, dict], str]:
    """({split: table} of ``PATH[=PREFIX]`` and of its ``<stem>-test.json`` when that exists, the row prefix)."""
    result, prefix = load_table(item)
    path = Path(item.partition("=")[0])
    tables = {result.get("split", "val_unseen"): result}
    test = path.with_name(f"{path.stem}-test.json")
    if test.exists():
        tables["test"], _ = load_table(str(test))
    return tables, prefix


def seed_values(row: dict, metric: str) -> list[float]:
    """Each seed's ``metric`` of a table row (fractions)."""
    return [float(e["metrics"][metric]) for e in row.get("per_seed", []) if metric in e.get("metrics", {})]


def pooled_std(a: list[float], b: list[float]) -> float:
    """The pooled sample standard deviation of two groups of seeds (nan when neither has two)."""
    dof = len(a) + len(b) - 2
    if dof < 1:
        return math.nan
    ss = sum(float(np.var(x, ddof=0)) * len(x) for x in (a, b) if len(x))
    return math.sqrt(ss / dof)


def collect(items: list[str], rows: tuple[str, ...] = ()) -> tuple[list[dict], list[str], list[str]]:
    """(entries, metrics, splits) of the rows of the tables ``items`` (``PATH[=PREFIX]``) named in ``rows`` (else
    all): per entry its name, seeds, ``steps`` ([steps, best_step] per seed) and ``{split: row}``."""
    entries, metrics, splits = [], [], []
    for item in items:
        tables, prefix = scored_splits(item)
        first = next(iter(tables.values()))
        metrics += [m for m in first.get("metrics", []) if m not in metrics]
        splits += [s for s in tables if s not in splits]
        for row in first["rows"]:
            if rows and row["name"] not in rows:
                continue
            by_split = {s: next((r for r in t["rows"] if r["name"] == row["name"]), None) for s, t in tables.items()}
            steps = [[e.get("steps"), e.get("best_step")] for e in row.get("per_seed", [])]
            entries.append({"name": f"{prefix}{row['name']}", "seeds": row.get("seeds", []), "steps": steps,
                            "splits": {s: r for s, r in by_split.items() if r is not None}})  # fmt: skip
    if not entries:
        raise InputError(f"--rows {' '.join(rows)}: in none of the tables")
    return entries, metrics, splits


def _cell(values: list[float]) -> str:
    if not values:
        return "—"
    mean = 100 * float(np.mean(values))
    return f"{mean:.2f} ± {100 * float(np.std(values, ddof=1)):.2f}" if len(values) > 1 else f"{mean:.2f}"


def markdown(entries: list[dict], metrics: list[str], splits: list[str], forward: dict[str, dict] | None = None,
             pair: tuple[str, str] | None = None, ratio: str = "sr") -> str:  # fmt: skip
    """The side-by-side table (percent, mean ± sample std over seeds), the forward ratio per split, and the margin
    of ``pair``."""
    forward = forward or {}
    head = ["row", "seeds", "steps (selected)"]
    for s in splits:
        head += [f"{s} {LABELS.get(m, m)}" for m in metrics]
        if s in forward:
            head.append(f"{s} {LABELS.get(ratio, ratio)} / forward")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in entries:
        steps = ", ".join(f"{n} ({b if b is not None else '-'})" for n, b in e["steps"] if n) or "—"
        cells = [e["name"], str(len(e["seeds"])), steps]
        for s in splits:
            row = e["splits"].get(s)
            cells += [_cell(seed_values(row, m)) if row else "—" for m in metrics]
            if s in forward:
                values = seed_values(row, ratio) if row else []
                base = float(forward[s].get(ratio, math.nan))
                cells.append(f"{np.mean(values) / base:.2f}x" if values and base > 0 else "—")
        lines.append("| " + " | ".join(cells) + " |")
    name = LABELS.get(ratio, ratio)
    base = [f"{s} {name} {100 * forward[s][ratio]:.2f}" for s in splits if ratio in forward.get(s, {})]
    notes = [f"- forward baseline: {', '.join(base)}"] if base else []
    if pair:
        by_name = {e["name"]: e for e in entries}
        missing = [n for n in pair if n not in by_name]
        if missing:
            raise InputError(f"--pair: no row {missing[0]!r} (rows: {', '.join(by_name)})")
        for s in splits:
            a, b = (seed_values(by_name[n]["splits"].get(s, {}), ratio) for n in pair)
            if not a or not b:
                continue
            diff = round(100 * float(np.mean(a) - np.mean(b)), 2) + 0.0  # + 0.0: no "-0.00"
            pooled = 100 * pooled_std(a, b)
            verdict = "no spread to compare with" if math.isnan(pooled) else (
                "larger than the pooled std" if abs(diff) > pooled else "within the pooled std")
            notes.append(f"- {pair[0]} minus {pair[1]}, {s} {name}: {diff:+.2f} (pooled std {pooled:.2f}): "
                         f"{verdict}")  # fmt: skip
    if notes:
        lines += ["", *notes]
    return "\n".join(lines) + "\n"


def read_forward(items: list[str]) -> dict[str, dict]:
    """``SPLIT=METRICS.json`` items -> {split: metrics} (``bsg eval-nav``'s mean metrics, or a record holding them
    under ``summary``)."""
    out = {}
    for item in items:
        split, sep, path = item.partition("=")
        if not sep or not split or not path:
            raise InputError(f"--forward {item}: expected SPLIT=METRICS.json (e.g. val_unseen=forward_metrics.json)")
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise InputError(f"{path}: not a readable metrics JSON ({e}; expected bsg eval-nav's output)") from e
        data = data.get("summary", data) if isinstance(data, dict) else data
        if not isinstance(data, dict) or "sr" not in data:
            raise InputError(f"{path}: no 'sr' (expected bsg eval-nav's mean metrics)")
        out[split] = data
    return out
