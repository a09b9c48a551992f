"""The config schemas' history: every field added after runs were recorded, in order, one list per config kind.

A run records its resolved config (``config.yaml``, the checkpoint). When a field is added to a config, the runs
recorded before it all behaved one way, the field's *former* value, which need not be today's default. Each kind's
:class:`Schema` lists those additions (:class:`Added`) in the order they were made; version N of the config is the
one with the first N fields, and every rule about old configs follows from the list:

- :meth:`Schema.upgrade` turns a saved config of any version into the current one: each field it lacks takes its
  former value, so an older run rebuilds, resumes and scores as it was trained, whatever today's defaults are;
- :meth:`Schema.key_view` is what run keys and store identities hash: the config without each added field that
  holds its former value, so a config that could have been written before a field existed keeps the key it had
  then (tests pin the keys of the shipped configs and of recorded tables);
- :meth:`Schema.version_of` says which version a saved config is (``run.json`` records ``config_version``).

A new field whose default changes what a run computes is added here with the value every earlier run had; one that
only adds a new option at the old behaviour's value is added the same way, so no recorded key moves.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass


@dataclass(frozen=True)
class Added:
    """``section.name`` added to the config on ``date``; runs recorded before had ``former``."""

    section: str
    name: str
    former: typing.Any
    date: str
    why: str


@dataclass(frozen=True)
class Schema:
    """One config kind's additions, oldest first: version ``i + 1`` added ``steps[i]``."""

    kind: str
    steps: tuple[Added, ...]

    @property
    def version(self) -> int:
        """The current version: the number of fields added after the first recorded runs."""
        return len(self.steps)

    def version_of(self, data: dict) -> int:
        """The version a saved config dict was written at: that of the latest added field it has (0: none)."""
        present = [i + 1 for i, s in enumerate(self.steps) if s.name in (data.get(s.section) or {})]
        return max(present, default=0)

    def upgrade(self, data: dict) -> dict:
        """A saved config dict at the current version: every added field it lacks at its former value (a copy,
        sections copied one level deep; a section the config does not have stays absent)."""
        out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
        for s in self.steps:
            if isinstance(out.get(s.section), dict):
                out[s.section].setdefault(s.name, s.former)
        return out

    def key_view(self, data: dict) -> dict:
        """What a key hashes of a config dict: without every added field that holds its former value (a copy)."""
        out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
        for s in self.steps:
            section = out.get(s.section)
            if isinstance(section, dict) and s.name in section and section[s.name] == s.former:
                del section[s.name]
        return out


DETECTOR = Schema(
    "detector",
    (
        Added("model", "decoder_attention", "global", "2026-12-24",
              "BEVFormer's deformable decoder; every earlier detector attended to all BEV cells"),
        Added("model", "decoder_points", 4, "2026-12-24", "the deformable decoder's samples per head"),
        Added("model", "decoder_image_attention", False, "2026-12-24",
              "DETR3D's camera-feature sampling in the decoder, off before"),
        Added("train", "until_flat", 0, "2026-12-25", "the plateau stop; every earlier run trained to max_steps"),
    ),
)  # fmt: skip

NAVIGATOR = Schema(  # the navigator's and pretraining's configs (their model and policy sections are the same)
    "navigator",
    (
        Added("policy", "fusion", "fixed", "2026-12-23", "learned fusion weights; the constants before"),
        Added("model", "pos_init_std", 1.0, "2026-12-23",
              "the text position embeddings' initial scale; N(0, 1) before, 0.02 the default since"),
        Added("policy", "path_teacher", "nearest", "2026-12-25",
              "R4R's demonstrator: the nearest reference node before, ordered (path order) an option"),
        Added("train", "until_flat", 0, "2026-12-25", "the plateau stop; every earlier run trained to max_steps"),
    ),
)  # fmt: skip
