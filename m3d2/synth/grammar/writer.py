"""The instruction writer of ``language="grammar"``: R2R and REVERIE instructions for the paths of one house."""

from __future__ import annotations

import numpy as np

from m3d2.synth.grammar.mentions import Mentions
from m3d2.synth.grammar.r2r import write_r2r
from m3d2.synth.grammar.reverie import write_reverie
from m3d2.synth.instructions import HouseTasks


class Writer:
    """The three R2R styles and the REVERIE phrasings for one house, drawing every choice from one generator."""

    def __init__(self, house: HouseTasks, rng: np.random.Generator):
        self.mentions = Mentions(house, rng)

    def r2r(self, path: list[int], heading: float) -> list[str]:
        """Three distinct instructions for a path of viewpoint indices, one in each style, in random order."""
        return write_r2r(self.mentions, path, heading)

    def reverie(self, path: list[int], obj: int) -> tuple[list[str], list[str]]:
        """(three short, three long) instructions for the target ``obj`` at the end of ``path``."""
        return write_reverie(self.mentions, path, obj)
