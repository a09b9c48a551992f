"""The protocol both experiment tables follow: ``bsg det-table`` (detector variants), ``bsg ablate`` (navigator rows).

1. *Select* the table's rows (a detector table's variants) a command runs and the seeds of each: ``--seeds``, or
   ``--seeds-for NAME=N`` for one row; a count below 1 or a name not in the table is one error
   (:func:`check_selection`).
2. *Plan*: each seed is a run folder ``DIR/runs/<key>``, the key a hash of what the run computes from (its config
   without the fields added later at their former value, :mod:`bsg.runtime.migrations`; the digests of its build,
   world and stores), so tables share runs and a rerun redoes only what is missing.
3. *Complete* every run: train or resume, then score the split, each step skipped when its files are there; a
   finished run without checkpoints (a restored record) is taken from its scores, and one that must score another
   split is an error naming its folder.
4. *The result*: per row its seeds, run folders (relative to DIR), every seed's scores, mean and sample standard
   deviation (:func:`stats`) and the paper's row; written as ``<table>.json``, ``.md`` and ``.png``
   (``bsg.runtime.run.write_table_files``), another split or probe into its own ``<table>-<tag>.*``.
5. *Records*: ``--export DOCS`` copies the table and packs its runs' records into ``DOCS/records.tar.gz``;
   ``--restore`` writes them back into a table folder (:mod:`bsg.experiments.records`).

The detector table is :mod:`bsg.experiments.det_table`; the navigator tables are the rest of this package.
"""

from __future__ import annotations

import numpy as np

from m3d2.errors import InputError


def check_selection(table: str, names: list[str], only: tuple[str, ...], only_flag: str, counts: dict[str, int],
                    seeds_for: dict[str, int]) -> None:  # fmt: skip
    """The errors of a table's selection: a run count (flag -> count) or a ``--seeds-for`` count below 1, a name in
    ``only`` (given with ``only_flag``) or in ``seeds_for`` that is not one of the table's ``names``."""
    low = [f"{flag} {n}" for flag, n in counts.items() if n < 1]
    low += [f"--seeds-for {name}={n}" for name, n in seeds_for.items() if n < 1]
    if low:
        raise InputError(f"{' / '.join(low)}: expected >= 1")
    for flag, given in ((only_flag, set(only)), ("--seeds-for", set(seeds_for))):
        unknown = given - set(names)
        if unknown:
            choices = ", ".join(names)
            raise InputError(f"{flag} {', '.join(sorted(unknown))}: not in table {table} (choose from {choices})")


def mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; 0 for a single value)."""
    a = np.asarray(values, dtype=np.float64)
    return float(a.mean()), (float(a.std(ddof=1)) if len(a) > 1 else 0.0)


def stats(values: list[dict], metrics) -> dict:
    """``mean`` and ``std`` (name -> metric -> value) of the metric dicts ``values`` (one per seed)."""
    pairs = {k: mean_std([v[k] for v in values]) for k in metrics}
    return {"mean": {k: m for k, (m, _) in pairs.items()}, "std": {k: s for k, (_, s) in pairs.items()}}
