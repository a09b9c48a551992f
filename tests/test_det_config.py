"""Detector config: paper defaults, shipped YAML files, unknown keys and wrong types are errors."""

import json

import numpy as np
import pytest

from bsg.det.config import DetConfig, apply_overrides, from_dict, key_dict, load_config, to_dict
from bsg.experiments.det_table import run_key
from bsg.experiments.identity import store_digest
from m3d2.errors import FormatError, InputError


def test_paper_defaults():
    c = DetConfig()
    # the additions of the demo are off by default: DETR3D queries, (sin, cos) yaw, no augmentation, no dense aux
    assert (c.model.query_init, c.model.query_content, c.model.yaw_code) == ("random", "embed", "sincos")
    assert (c.model.perspective_aux, c.model.bev_aux, c.data.max_rotation, c.data.mirror_prob) == (False, False, 0, 0)
    assert not c.train.amp
    assert (c.model.bev_h, c.model.bev_w, c.model.x_range, c.model.y_range) == (11, 11, (-5.0, 5.0), (-5.0, 5.0))
    assert (c.model.num_z, c.model.z_range) == (4, (-1.0, 2.0))
    assert (c.model.decoder_attention, c.model.decoder_points) == ("deformable", 4)  # BEVFormer's decoder
    assert (c.loss.focal_alpha, c.loss.focal_gamma, c.loss.cls_weight, c.loss.bbox_weight) == (0.25, 2.0, 2.0, 0.25)
    assert (c.loss.match_cls_cost, c.loss.match_bbox_cost, c.loss.aux_loss) == (2.0, 0.25, True)
    assert (c.optim.lr, c.optim.weight_decay) == (1e-4, 0.01)


@pytest.mark.parametrize("name", ["det_tiny", "det_demo", "det_paper.yaml"])
def test_shipped_configs_load_and_round_trip(name):
    cfg = load_config(name)
    assert from_dict(to_dict(cfg)) == cfg


def test_paper_yaml_equals_defaults_where_it_states_paper_values():
    paper, default = load_config("det_paper"), DetConfig()
    assert paper.model == default.model and paper.loss == default.loss and paper.optim == default.optim


def test_unknown_key_is_an_error(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("model:\n  num_zz: 8\n")
    with pytest.raises(FormatError, match=r"model\.num_zz"):
        load_config(p)
    p.write_text("modle:\n  num_z: 8\n")
    with pytest.raises(FormatError, match="modle"):
        load_config(p)


def test_wrong_type_in_yaml_names_the_field(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("model:\n  num_z: 2.5\n")
    with pytest.raises(FormatError, match=r"model\.num_z.*integer"):
        load_config(p)


def test_overrides_are_type_checked():
    cfg = apply_overrides(DetConfig(), ["model.num_z=8", "optim.lr=1e-3", "data.image_size=[64, 80]"])
    assert (cfg.model.num_z, cfg.optim.lr, cfg.data.image_size) == (8, 1e-3, (64, 80))
    for bad, match in [
        ("model.num_z=abc", "integer"),
        ("model.num_zed=3", "unknown"),
        ("num_z=3", "section.key"),
        ("model.aux=1", "unknown"),
        ("loss.aux_loss=3", "true or false"),
        ("data.image_size=[1, 2, 3]", "list of 2"),
        ("model.box_mode=obbb", "obb or aabb"),
        ("model.yaw_code=sin", "sincos, sincos2 or sincos4"),
        ("model.query_init=anchors", "random or grid"),
        ("model.query_content=bev", "embed unless grid"),
        ("data.max_rotation=200", r"\[0, 180\]"),
        ("data.mirror_prob=1.5", r"\[0, 1\]"),
        ("train.amp=1", "true or false"),
    ]:
        with pytest.raises(InputError, match=match):
            apply_overrides(DetConfig(), [bad])


def test_validation_of_values():
    with pytest.raises(InputError, match="multiple of model.num_heads"):
        apply_overrides(DetConfig(), ["model.embed_dim=100", "model.num_heads=8"])
    with pytest.raises(InputError, match="z_range"):
        apply_overrides(DetConfig(), ["model.z_range=[2, -1]"])


def test_a_field_added_later_leaves_the_run_and_store_keys_as_they_were(tmp_path):
    """Detector runs (``bsg det-table``) and the stores extracted from them
    (``bsg.experiments.identity.store_digest``) are found by keys over the config: a field added later
    (bsg.runtime.migrations.DETECTOR) is left out while it holds the value every earlier run had, so the recorded runs
    keep their keys (pinned: the keys before the field existed, when every run had the global decoder; the default
    is now BEVFormer's deformable one)."""
    former = ["model.decoder_attention=global"]
    assert run_key(load_config("det_demo", former), "x") == "2bcd9f7cc9e26783"
    assert run_key(load_config("det_paper", former), "x") == "c63340b3943aa633"
    deformable = load_config("det_demo")
    assert deformable.model.decoder_attention == "deformable"
    assert run_key(deformable, "x") != "2bcd9f7cc9e26783"
    assert key_dict(to_dict(deformable))["model"]["decoder_attention"] == "deformable"
    assert "decoder_points" not in key_dict(to_dict(deformable))["model"]  # 4 is its neutral value
    image = load_config("det_demo", ["model.decoder_image_attention=true"])
    assert run_key(image, "x") not in ("2bcd9f7cc9e26783", run_key(deformable, "x"))
    full = to_dict(load_config("det_demo", former))
    assert "decoder_attention" in full["model"] and "decoder_attention" not in key_dict(full)["model"]
    assert "decoder_attention" in full["model"]  # key_dict copies, it does not change its input
    digests = []
    for config in (full, key_dict(full)):  # a store's meta.json written after the field, and before it
        store = tmp_path / f"s{len(digests)}"
        store.mkdir()
        (store / "meta.json").write_text(json.dumps({"config": config, "git": f"rev{len(digests)}"}))
        np.save(store / "features.npy", np.zeros((2, 3), np.float16))
        digests.append(store_digest(store))
    assert digests[0] == digests[1]
