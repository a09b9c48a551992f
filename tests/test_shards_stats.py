"""``m3d2 stats``: counts equal a direct count of the tables; the table carries the paper's numbers."""

from __future__ import annotations

import json

import duckdb

from m3d2.annotations import class_names
from m3d2.cli import main
from m3d2.shards.stats import PAPER_STATS, compute_stats, format_table


def test_counts_match_a_direct_count(built):
    stats = compute_stats(built)
    assert list(stats) == ["train", "val_unseen", "test"]
    q = f"read_parquet('{built}/%s/*/*.parquet', hive_partitioning = true)"
    for split, s in stats.items():
        n_vp, n_with = duckdb.sql(f"select count(*), count(*) filter (num_boxes > 0) from {q % 'viewpoints'} "
                                  f"where split = '{split}'").fetchall()[0]
        assert (s["viewpoints"], s["viewpoints_with_boxes"]) == (n_vp, n_with)
        rows = dict(duckdb.sql(f"select class_name, count(*) from {q % 'boxes'} where split = '{split}' "
                               "group by class_name").fetchall())
        assert s["per_class"] == {c: rows.get(c, 0) for c in class_names()}
        assert s["boxes"] == sum(rows.values()) > 0


def test_paper_numbers_add_up_and_are_printed(built, capsys):
    for _, per_class, total in PAPER_STATS.values():
        assert sum(per_class) == total and len(per_class) == 17
    text = format_table(compute_stats(built))
    assert "92221" in text and "12314" in text and "20432" in text and "paper (val unseen)" in text
    assert main(["stats", str(built)]) == 0
    out = capsys.readouterr().out
    assert "monitor" in out and "target objects without a box" in out
    assert main(["stats", str(built), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["splits"]) == {"train", "val_unseen", "test"} and data["totals"]["scans_ok"] == 3
