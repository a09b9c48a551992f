"""Reading the ground truth of a split and validating prediction tables (Parquet, dataset folders, JSON lines)."""

import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from eval_fixtures import write_build

from m3d2.errors import FormatError, InputError
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.eval.predictions import (
    PREDICTION_COLUMNS,
    RowFormatError,
    load_predictions,
    oracle_predictions,
    predictions_table,
    write_predictions,
)

BOX = [0.5, -1.0, 0.2, 1.0, 0.6, 0.8, 0.3]


@pytest.fixture
def build(tmp_path):
    vps = [("val_unseen", "scanA", "v1"), ("val_unseen", "scanA", "v2"), ("val_unseen", "scanB", "v1"),
           ("train", "scanT", "t1")]  # fmt: skip
    boxes = [("val_unseen", "scanA", "v1", "chair", BOX), ("val_unseen", "scanB", "v1", "table", BOX),
             ("train", "scanT", "t1", "sofa", BOX)]  # fmt: skip
    return write_build(tmp_path / "build", vps, boxes)


def row(**changes):
    r = {"scan": "scanA", "viewpoint": "v1", "class_name": "chair", "score": 0.9}
    r.update(zip(("cx", "cy", "cz", "dx", "dy", "dz", "yaw"), BOX))
    r.update(changes)
    return r


def write_jsonl(path, rows, blank_line_after=None):
    lines = []
    for i, r in enumerate(rows):
        lines.append(json.dumps(r))
        if i == blank_line_after:
            lines.append("")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_parquet(path, rows):
    pq.write_table(pa.Table.from_pylist(rows), path)
    return path


def test_ground_truth_of_one_split(build):
    gt = load_ground_truth(build, "val_unseen")
    assert sorted(zip(gt.scans, gt.viewpoints)) == [("scanA", "v1"), ("scanA", "v2"), ("scanB", "v1")]
    assert sorted(gt.class_name) == ["chair", "table"]
    np.testing.assert_array_equal(gt.boxes[0], BOX)
    assert gt.record["boxes"]["files"] == 2 and len(gt.record["boxes"]["sha256"]) == 64


def test_unknown_split_and_missing_folder(build, tmp_path):
    with pytest.raises(InputError, match="available: train, val_unseen"):
        load_ground_truth(build, "test")
    with pytest.raises(InputError, match="not a build folder"):
        load_ground_truth(tmp_path / "nothing", "val_unseen")


def test_bad_ground_truth_box_is_a_format_error(tmp_path):
    root = write_build(tmp_path / "b", [("val_unseen", "s", "v")], [("val_unseen", "s", "v", "chair", [0] * 7)])
    with pytest.raises(FormatError, match="sizes > 0"):
        load_ground_truth(root, "val_unseen")


@pytest.mark.parametrize("suffix", [".parquet", ".jsonl"])
def test_valid_predictions_round_trip_and_are_canonicalised(build, tmp_path, suffix):
    gt = load_ground_truth(build, "val_unseen")
    rows = [row(), row(viewpoint="v2", dx=0.5, dy=2.0, yaw=3.0, score=1), row(scan="scanB", class_name="table")]
    path = tmp_path / f"p{suffix}"
    (write_parquet if suffix == ".parquet" else write_jsonl)(path, rows)
    p = load_predictions(path, gt)
    assert len(p) == 3 and p.record["rows"] == 3 and len(p.record["sha256"]) == 64
    assert p.boxes[1, 3] == 2.0 and p.boxes[1, 4] == 0.5  # dx >= dy after canonicalisation
    assert -math.pi / 2 <= p.boxes[1, 6] < math.pi / 2
    assert p.boxes[1, 6] == pytest.approx(3.0 + math.pi / 2 - math.pi)  # turned 90 degrees, wrapped by pi


def test_dataset_folder_and_extra_columns(build, tmp_path):
    gt = load_ground_truth(build, "val_unseen")
    table = pa.Table.from_pylist([row(extra=1), row(scan="scanB", class_name="table", extra=2)])
    ds.write_dataset(table, tmp_path / "preds", format="parquet", partitioning=["scan"], partitioning_flavor="hive")
    p = load_predictions(tmp_path / "preds", gt)
    assert sorted(p.scan) == ["scanA", "scanB"]


BAD_ROWS = [
    ({"class_name": "unicorn"}, "unknown class", "class_name"),
    ({"viewpoint": "nowhere"}, "unknown viewpoint", "viewpoint"),
    ({"scan": "scanT", "viewpoint": "t1"}, "unknown viewpoint", "viewpoint"),  # another split
    ({"cy": float("nan")}, "non-finite box", "cy"),
    ({"yaw": float("inf")}, "non-finite box", "yaw"),
    ({"dz": -0.1}, "non-positive size", "dz"),
    ({"dx": 0.0}, "non-positive size", "dx"),
    ({"score": 1.5}, "score outside [0, 1]", "score"),
    ({"score": -0.01}, "score outside [0, 1]", "score"),
    ({"score": float("nan")}, "score outside [0, 1]", "score"),
    ({"score": None}, "missing value", "score"),
]


@pytest.mark.parametrize("suffix", [".parquet", ".jsonl"])
@pytest.mark.parametrize("change, reason, field", BAD_ROWS)
def test_invalid_rows_name_file_row_line_and_field(build, tmp_path, suffix, change, reason, field):
    gt = load_ground_truth(build, "val_unseen")
    rows = [row(), row(), row(**change)]
    path = tmp_path / f"p{suffix}"
    if suffix == ".parquet":
        write_parquet(path, rows)
    else:
        write_jsonl(path, rows, blank_line_after=0)  # the bad row sits on line 4
    with pytest.raises(RowFormatError) as e:
        load_predictions(path, gt)
    err = e.value
    assert err.row == 2 and err.field == field and str(path) in str(err) and "\n" not in str(err)
    assert err.line == (None if suffix == ".parquet" else 4)
    assert ("row 2" in str(err)) and (suffix == ".parquet" or f"{path}:4:" in str(err))

    p = load_predictions(path, gt, drop_invalid=True)
    assert len(p) == 2 and p.dropped == {reason: 1}


def test_drop_invalid_counts_each_reason(build, tmp_path):
    gt = load_ground_truth(build, "val_unseen")
    rows = [row(), row(class_name="x"), row(class_name="y"), row(dx=-1), row(score=2, dx=-1)]
    p = load_predictions(write_parquet(tmp_path / "p.parquet", rows), gt, drop_invalid=True)
    assert len(p) == 1 and p.dropped == {"unknown class": 2, "non-positive size": 2}


def test_jsonl_wrong_type_and_broken_lines(build, tmp_path):
    gt = load_ground_truth(build, "val_unseen")
    with pytest.raises(RowFormatError, match="field 'score'") as e:
        load_predictions(write_jsonl(tmp_path / "a.jsonl", [row(score="high")]), gt)
    assert e.value.line == 1
    bad = tmp_path / "b.jsonl"
    bad.write_text(json.dumps(row()) + "\n{not json\n")
    with pytest.raises(FormatError) as e:
        load_predictions(bad, gt)
    assert e.value.line == 2
    missing = {k: v for k, v in row().items() if k != "yaw"}
    with pytest.raises(FormatError, match="'yaw'"):
        load_predictions(write_jsonl(tmp_path / "c.jsonl", [missing]), gt)


def test_missing_or_mistyped_parquet_columns(build, tmp_path):
    gt = load_ground_truth(build, "val_unseen")
    rows = [{k: v for k, v in row().items() if k != "score"}]
    with pytest.raises(FormatError, match="field 'score'") as e:
        load_predictions(write_parquet(tmp_path / "a.parquet", rows), gt)
    assert not isinstance(e.value, RowFormatError)
    with pytest.raises(FormatError, match="numeric column"):
        load_predictions(write_parquet(tmp_path / "b.parquet", [row(cx="1.0")]), gt)
    with pytest.raises(InputError):
        load_predictions(tmp_path / "c.csv", gt)


def test_empty_prediction_files(build, tmp_path):
    gt = load_ground_truth(build, "val_unseen")
    (tmp_path / "e.jsonl").write_text("")
    assert len(load_predictions(tmp_path / "e.jsonl", gt)) == 0
    empty = predictions_table([], [], [], [], np.zeros((0, 7)))
    write_predictions(empty, tmp_path / "e.parquet")
    assert len(load_predictions(tmp_path / "e.parquet", gt)) == 0


@pytest.mark.parametrize("suffix", [".parquet", ".jsonl"])
def test_write_predictions_round_trip(build, tmp_path, suffix):
    gt = load_ground_truth(build, "val_unseen")
    oracle = oracle_predictions(gt)
    table = predictions_table(oracle.scan, oracle.viewpoint, oracle.class_name, oracle.score, oracle.boxes)
    assert table.column_names == list(PREDICTION_COLUMNS)
    write_predictions(table, tmp_path / f"o{suffix}")
    back = load_predictions(tmp_path / f"o{suffix}", gt)
    np.testing.assert_array_equal(back.boxes, oracle.boxes)
    assert list(back.class_name) == list(oracle.class_name)
