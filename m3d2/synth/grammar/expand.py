"""Weighted random expansion of :data:`~.rules.RULES`, and tidying an expansion into one instruction."""

from __future__ import annotations

import functools
import re

import numpy as np

from m3d2.synth.grammar.rules import RULES

_SYMBOL = re.compile(r"<(\w+)>")
_SLOT = re.compile(r"\{(\w+)\}")
_WEIGHT = re.compile(r"^(.*?)\s*\*(\d+)$")


@functools.cache
def _alternatives(symbol: str) -> tuple[tuple[str, int], ...]:
    """(text, weight) of each alternative of a rule."""
    out = []
    for alt in RULES[symbol].split("|"):
        m = _WEIGHT.match(alt.strip())
        out.append((m.group(1), int(m.group(2))) if m else (alt.strip(), 1))
    return tuple(out)


@functools.cache
def _eligible(text: str, given: frozenset[str]) -> bool:
    """Whether every slot that ``text`` names is given and every symbol in it has an eligible alternative."""
    if not set(_SLOT.findall(text)) <= given:
        return False
    return all(any(_eligible(a, given) for a, _ in _alternatives(s)) for s in _SYMBOL.findall(text))


class Grammar:
    """Weighted random expansion of :data:`RULES`. A slot value is a string, or a list of strings (one is
    drawn at every use); a slot that is missing, None or empty makes the alternatives naming it ineligible."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def pick(self, options: list):
        return options[int(self.rng.integers(len(options)))]

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def __call__(self, text: str, **slots) -> str:
        slots = {k: v for k, v in slots.items() if v}
        given = frozenset(slots)

        def symbol(m: re.Match) -> str:
            alts = [(a, w) for a, w in _alternatives(m.group(1)) if _eligible(a, given)]
            if not alts:
                raise ValueError(f"no alternative of <{m.group(1)}> fits the slots {sorted(given)}")
            w = np.array([w for _, w in alts], dtype=np.float64)
            return self(alts[int(self.rng.choice(len(alts), p=w / w.sum()))][0], **slots)

        def slot(m: re.Match) -> str:
            value = slots[m.group(1)]
            return value if isinstance(value, str) else self.pick(value)

        return _SLOT.sub(slot, _SYMBOL.sub(symbol, text))


def tidy(text: str) -> str:
    """One instruction from an expansion: single spaces, no space before punctuation, no doubled punctuation,
    capitals after sentence ends, a final full stop."""
    text = re.sub(r"\s+", " ", text).strip(" ,;")
    text = re.sub(r"\s+([,.;:!?])", r"\1", text)
    text = re.sub(r"[,;:]+\s*([,.;!?])", r"\1", text)
    text = re.sub(r"([.!?])[.,;]+", r"\1", text)
    text = re.sub(r"(^|[.!?]\s+)([a-z])", lambda m: m.group(1) + m.group(2).upper(), text)
    text = re.sub(r"\bi(?=\b|')", "I", text)
    text = text if text.endswith((".", "!", "?")) else text + "."
    return re.sub(r"((?:^|(?<=[.!?] ))(?:Could|Can|Would) you[^.!?]*)\.", r"\1?", text)
