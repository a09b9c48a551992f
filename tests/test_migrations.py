"""The config schemas' history (bsg.runtime.migrations): a saved config of any version upgrades to the current one
with each added field at its former value, keys leave those fields out at that value, and the history names only
fields the configs have."""

from __future__ import annotations

import dataclasses

import pytest

from bsg.det.config import DetConfig
from bsg.navigator.config import NavConfig
from bsg.navigator.config import from_dict as nav_from_dict
from bsg.navigator.pretrain_config import PretrainConfig
from bsg.runtime.config import load_config, to_dict
from bsg.runtime.migrations import DETECTOR, NAVIGATOR


def _before(data: dict, schema, version: int) -> dict:
    """``data`` as written at ``version``: without the fields added after it."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for added in schema.steps[version:]:
        out[added.section].pop(added.name)
    return out


@pytest.mark.parametrize("schema, cls", [(DETECTOR, DetConfig), (NAVIGATOR, NavConfig), (NAVIGATOR, PretrainConfig)])
def test_the_history_names_fields_of_the_config_in_the_order_they_were_added(schema, cls):
    current = to_dict(cls())
    for added in schema.steps:
        assert added.name in current[added.section], (schema.kind, added)
    assert [a.date for a in schema.steps] == sorted(a.date for a in schema.steps)
    assert schema.version == len(schema.steps) and schema.version_of(current) == schema.version


SHIPPED = [(DETECTOR, DetConfig, "det_demo"), (NAVIGATOR, NavConfig, "nav_demo")]


@pytest.mark.parametrize("schema, cls, shipped", SHIPPED)
def test_a_config_of_every_former_version_upgrades_to_the_current_one_at_the_former_values(schema, cls, shipped):
    current = to_dict(load_config(cls, shipped))
    for version in range(schema.version + 1):
        old = _before(current, schema, version)
        assert schema.version_of(old) == version
        upgraded = schema.upgrade(old)
        assert schema.version_of(upgraded) == schema.version and old == _before(current, schema, version)  # a copy
        for added in schema.steps[version:]:
            assert upgraded[added.section][added.name] == added.former
        for added in schema.steps[:version]:  # what it had stays
            assert upgraded[added.section][added.name] == current[added.section][added.name]


def test_keys_leave_out_exactly_the_added_fields_at_their_former_values():
    former = to_dict(load_config(NavConfig, "nav_demo", ["model.pos_init_std=1.0"]))
    view = NAVIGATOR.key_view(former)
    assert "pos_init_std" not in view["model"] and "fusion" not in view["policy"]  # both at the former value
    assert view == NAVIGATOR.key_view(_before(former, NAVIGATOR, 0)) == _before(former, NAVIGATOR, 0)
    today = to_dict(load_config(NavConfig, "nav_demo"))
    assert NAVIGATOR.key_view(today)["model"]["pos_init_std"] == 0.02 and "pos_init_std" in today["model"]
    learned = to_dict(load_config(NavConfig, "nav_demo", ["policy.fusion=learned"]))
    assert NAVIGATOR.key_view(learned)["policy"]["fusion"] == "learned"


def test_a_navigator_checkpoint_saved_before_the_fields_existed_reads_as_it_was_trained():
    """The position embeddings' scale of a run saved before ``model.pos_init_std`` is the former N(0, 1), not today's
    default 0.02 (what ``load_navigator`` and ``--resume`` read)."""
    saved = _before(to_dict(NavConfig()), NAVIGATOR, 0)
    cfg = nav_from_dict(NAVIGATOR.upgrade(saved))
    assert (cfg.model.pos_init_std, cfg.policy.fusion) == (1.0, "fixed")
    assert NavConfig().model.pos_init_std == 0.02
    assert dataclasses.replace(cfg.model, pos_init_std=0.02) == NavConfig().model
