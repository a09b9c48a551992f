"""Pinned evaluation numbers. Change them only on purpose, and add a line to the history.

History:
- v1 (m3d2_indoor_v1): fixture build random_build(seed=0, 9 viewpoints x 6 boxes), predictions
  jitter_predictions(0.1, 0.1, 0.1, drop=0.1, false_positives=0.2, seed=0). First pinned values.
- v1 (m3d2_indoor_v1), generated world: the session's tiny world (conftest.TINY: m3d2 synth, 3 houses, seed 0,
  64x48) built with the default build config, val_unseen, same jitter. First pinned values (synth with the
  denser room contents and REVERIE starts out of sight of the target; build with area-weighted PCA).
  A change of synth, build or eval that moves these numbers must update them here, with a line saying why.
"""

import pytest
from eval_fixtures import random_build

from m3d2.eval import evaluate
from m3d2.eval.ground_truth import load_ground_truth
from m3d2.eval.perturb import jitter_predictions
from m3d2.eval.predictions import predictions_from_table

PINNED = {
    "mAP@0.25": 0.8635198135198136,
    "mAR@0.25": 0.8635198135198136,
    "mAP@0.50": 0.4695687645687646,
    "mAR@0.50": 0.5911421911421911,
}


def test_pinned_metrics_on_the_fixture_build(tmp_path):
    build = random_build(tmp_path / "build", seed=0, n_viewpoints=9, boxes_per_viewpoint=6)
    gt = load_ground_truth(build, "val_unseen")
    table = jitter_predictions(gt, 0.1, 0.1, 0.1, drop=0.1, false_positives=0.2, seed=0)
    summary = evaluate(build, "val_unseen", predictions_from_table(table, gt)).summary()
    for key, value in PINNED.items():
        assert summary[key] == pytest.approx(value, abs=1e-12), key


PINNED_GENERATED_WORLD = {
    "mAP@0.25": 0.712284066334249,
    "mAR@0.25": 0.7310240525694734,
    "mAP@0.50": 0.4089918404891555,
    "mAR@0.50": 0.4615197897053506,
}


def test_pinned_metrics_on_the_generated_world(built):
    """End to end: m3d2 synth -> m3d2 build -> jittered ground truth -> m3d2 eval."""
    gt = load_ground_truth(built, "val_unseen")
    table = jitter_predictions(gt, 0.1, 0.1, 0.1, drop=0.1, false_positives=0.2, seed=0)
    summary = evaluate(built, "val_unseen", predictions_from_table(table, gt)).summary()
    assert len(summary["per_class"]) == 17
    for key, value in PINNED_GENERATED_WORLD.items():
        assert summary[key] == pytest.approx(value, abs=1e-12), key
