"""The navigator's numbers are pinned (``tests/navigator_pin.py``): speed work must leave them where they are."""

from __future__ import annotations

import json

import pytest
from navigator_pin import PIN, compare, pinned_run


@pytest.mark.parametrize("dataset", ["r2r", "reverie"])
def test_a_short_training_run_gives_the_pinned_losses_and_logits(dataset):
    compare(pinned_run(dataset), json.loads(PIN.read_text())[dataset])
