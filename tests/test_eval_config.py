"""The shipped eval config, its validation, and the result data classes' round trip."""

import json

import pytest

from m3d2.annotations import class_names
from m3d2.errors import FormatError, InputError
from m3d2.eval.config import EvalConfig, load_config, shipped_configs, threshold_key
from m3d2.eval.data_classes import ClassMetrics, EvalResult, ThresholdMetrics


def test_shipped_config_is_the_paper_protocol():
    cfg = load_config()
    assert "m3d2_indoor_v1" in shipped_configs()
    assert cfg.iou_thresholds == (0.25, 0.5)
    assert cfg.classes == class_names()
    assert EvalConfig.deserialize(cfg.serialize()) == cfg


def write(tmp_path, **changes):
    data = load_config().serialize() | changes
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"extra": 1}, "extra"),
        ({"iou_thresholds": [0.25, 1.0]}, "iou_thresholds"),
        ({"iou_thresholds": []}, "iou_thresholds"),
        ({"iou_thresholds": "0.5"}, "iou_thresholds"),
        ({"iou_thresholds": [0.5, 0.5]}, "iou_thresholds"),
        ({"classes": ["chair", "unicorn"]}, "classes"),
        ({"classes": ["chair", "chair"]}, "classes"),
        ({"version": True}, "version"),
        ({"version": 0}, "version"),
        ({"name": ""}, "name"),
    ],
)
def test_invalid_configs_name_the_field(tmp_path, changes, field):
    path = write(tmp_path, **changes)
    with pytest.raises(FormatError) as e:
        load_config(path)
    assert e.value.field == field and str(path) in str(e.value)


def test_missing_key_and_unknown_name(tmp_path):
    data = load_config().serialize()
    del data["classes"]
    path = tmp_path / "c.json"
    path.write_text(json.dumps(data))
    with pytest.raises(FormatError, match="classes"):
        load_config(path)
    with pytest.raises(InputError, match="m3d2_indoor_v1"):
        load_config("no_such_config")


def test_threshold_override_is_validated():
    cfg = load_config().with_thresholds([0.5])
    assert cfg.iou_thresholds == (0.5,)
    with pytest.raises(InputError, match="iou_thresholds"):
        load_config().with_thresholds([1.5])


def test_threshold_key():
    assert threshold_key(0.5) == "0.50" and threshold_key(0.25) == "0.25" and threshold_key(0.125) == "0.125"


def test_result_round_trip_and_summary_keys():
    cfg = load_config().with_thresholds([0.25, 0.5])
    classes = tuple(
        ClassMetrics(name, 2, 1, (ThresholdMetrics(0.25, 0.5, 0.5, 1, 0, (0.5,), (1.0,), (0.9,)),
                                  ThresholdMetrics(0.5, 0.0, 0.0, 0, 1)))
        if name == "chair" else ClassMetrics(name, 0, 0, (ThresholdMetrics(0.25, None, None, 0, 0),
                                                          ThresholdMetrics(0.5, None, None, 0, 0)))
        for name in cfg.classes
    )  # fmt: skip
    result = EvalResult(cfg, "val_unseen", classes, {"x": 1}, {"unknown class": 2}, {})
    assert EvalResult.deserialize(json.loads(json.dumps(result.serialize()))).serialize() == result.serialize()
    s = result.summary()
    assert s["mAP@0.25"] == 0.5 and s["mAR@0.25"] == 0.5 and s["mAP@0.50"] == 0.0 and s["mAR@0.50"] == 0.0
    assert list(s["per_class"]) == ["chair"]
    assert set(s["per_class"]["chair"]) >= {"AP@0.25", "AR@0.25", "AP@0.50", "AR@0.50"}
    assert len(s["excluded_classes"]) == 16 and s["eval_config"] == cfg.serialize()


def test_curve_arrays_must_match_the_true_positives():
    with pytest.raises(ValueError):
        ThresholdMetrics(0.5, 1.0, 1.0, 2, 0, (0.5,), (1.0,), (0.9,))
