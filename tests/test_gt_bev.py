"""``bsg gt-bev``: the ground-truth BEV store (perfect-detection input of the navigator)."""

from __future__ import annotations

import numpy as np
import pytest

from bsg.cli import main as bsg_main
from bsg.det.projection import bev_cell_centres
from bsg.features.bev import BevStore, write_bev_store
from bsg.writers.gt_bev import grid_of, rasterise
from m3d2.shards.reader import ShardReader

CENTRES = bev_cell_centres(11, 11, (-5.0, 5.0), (-5.0, 5.0)).numpy().astype(np.float64)
CELL = 10.0 / 11


def _cell(x, y):
    return int(np.floor((y + 5) / CELL)) * 11 + int(np.floor((x + 5) / CELL))


def test_grid_of_recovers_the_detector_grid():
    h, w, xr, yr = grid_of(CENTRES)
    assert (h, w) == (11, 11)
    np.testing.assert_allclose(xr, (-5, 5), atol=1e-6)
    np.testing.assert_allclose(yr, (-5, 5), atol=1e-6)
    wide = bev_cell_centres(4, 6, (-3.0, 3.0), (-2.0, 2.0)).numpy()
    assert grid_of(wide)[:2] == (4, 6)


def test_a_box_filling_one_cell_occupies_that_cell_only():
    c = CENTRES[_cell(1.0, -2.0)]
    box = np.array([[c[0], c[1], 0.0, CELL, CELL, 1.0, 0.0]])
    out = rasterise(box, np.array([3]), CENTRES, 17)
    assert out.shape == (121, 34)
    q = _cell(1.0, -2.0)
    assert out[q, 3] == pytest.approx(1.0) and out[q, 17 + 3] == 1.0
    rest = np.delete(out, q, axis=0)
    assert rest.sum() == 0.0 and np.delete(out[q], [3, 20]).sum() == 0.0


def test_footprint_fractions_follow_the_rotated_rectangle():
    # a 2 x 0.2 m box turned by 90 degrees covers a column of cells along y, not a row along x
    box = np.array([[0.0, 0.0, 0.0, 2.0, 0.2, 1.0, np.pi / 2]])
    occ = rasterise(box, np.array([1]), CENTRES, 17)[:, 1].reshape(11, 11)  # rows along y, columns along x
    assert occ[:, 5].sum() > 0 and occ[5, :].sum() == pytest.approx(occ[5, 5])
    assert occ[4, 5] > 0 and occ[6, 5] > 0 and occ[5, 4] == 0
    # area: the sum of fractions times the cell area approximates the footprint (4 x 4 samples per cell)
    big = np.array([[0.3, -0.2, 0.0, 3.0, 2.0, 1.0, 0.4]])
    frac = rasterise(big, np.array([0]), CENTRES, 17)[:, 0]
    assert frac.sum() * CELL**2 == pytest.approx(6.0, rel=0.1)
    # two boxes of one class in one cell add up, capped at 1; centres count both
    two = np.array([[c[0], c[1], 0, CELL, CELL, 1, 0] for c in [CENTRES[60], CENTRES[60]]])
    out = rasterise(two, np.array([2, 2]), CENTRES, 17)
    assert out[60, 2] == 1.0 and out[60, 17 + 2] == 2.0


def test_centres_outside_the_grid_count_nowhere_and_no_boxes_give_zeros():
    out = rasterise(np.array([[7.0, 0.0, 0.0, 0.3, 0.3, 1.0, 0.0]]), np.array([5]), CENTRES, 17)
    assert out.sum() == 0.0
    assert rasterise(np.zeros((0, 7)), np.zeros(0, dtype=np.int64), CENTRES, 17).sum() == 0.0


def test_gt_bev_cli_writes_a_store_alone_and_appended_to_a_learned_one(built, tmp_path, capsys):
    reader = ShardReader(built)
    keys = reader.keys()
    assert bsg_main(["gt-bev", "--shards", str(built), "-o", str(tmp_path / "gt"), "--no-progress"]) == 0
    gt = BevStore(tmp_path / "gt")
    assert gt.features.shape == (len(keys), 121, 34) and gt.meta["shards"].startswith("..")
    np.testing.assert_allclose(gt.cell_centres, CENTRES, atol=1e-6)
    s = reader.sample(*keys[0], images=False)
    np.testing.assert_array_equal(gt.get(*keys[0]), rasterise(s.boxes, s.class_ids, CENTRES, 17))
    inside = (np.abs(s.boxes[:, :2]) < 5).all(axis=1).sum()
    assert gt.get(*keys[0])[:, 17:].sum() == inside  # every centre inside the grid counted once

    rng = np.random.default_rng(0)
    learned = rng.normal(size=(len(keys), 121, 8)).astype(np.float32)
    write_bev_store(tmp_path / "learned", keys, [learned], CENTRES.astype(np.float32), "float32", {"test": 1})
    out = tmp_path / "both"
    assert (
        bsg_main(
            ["gt-bev", "--shards", str(built), "-o", str(out), "--with", str(tmp_path / "learned"), "--no-progress"]
        )
        == 0
    )
    both = BevStore(out)
    assert both.features.shape == (len(keys), 121, 42)
    np.testing.assert_array_equal(both.features[:, :, :8], learned)
    np.testing.assert_array_equal(both.features[:, :, 8:], gt.features)
    assert both.meta["store"] == "../learned" and both.meta["with_dim"] == 8

    write_bev_store(tmp_path / "part", keys[1:], [learned[1:]], CENTRES.astype(np.float32), "float32", {})
    capsys.readouterr()
    args = ["gt-bev", "--shards", str(built), "-o", str(tmp_path / "x"), "--with", str(tmp_path / "part")]
    assert bsg_main(args) == 2
    assert "no BEV features for 1 of" in capsys.readouterr().err
    assert not (tmp_path / "x" / "meta.json").exists()
