"""The evaluation config: a named, versioned JSON file shipped in ``m3d2/eval/configs/``, validated on load."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from m3d2.annotations import class_names
from m3d2.errors import FormatError, InputError

DEFAULT_CONFIG = "m3d2_indoor_v1"

_FIELDS = {"name": str, "version": int, "description": str, "iou_thresholds": list, "classes": list}


def threshold_key(threshold: float) -> str:
    """The text of a threshold in metric names: ``0.5 -> '0.50'`` (``mAP@0.50``); more digits kept if needed."""
    text = f"{threshold:.2f}"
    return text if float(text) == threshold else repr(float(threshold))


def _problem(values: dict) -> tuple[str, str, object] | None:
    """The first invalid field of a config as (field, expected, got), or None."""
    if not values["name"]:
        return "name", "a non-empty string", values["name"]
    if values["version"] < 1:
        return "version", "an integer >= 1", values["version"]
    thresholds = values["iou_thresholds"]
    if not thresholds:
        return "iou_thresholds", "at least one threshold", thresholds
    for t in thresholds:
        if isinstance(t, bool) or not isinstance(t, int | float) or not 0 < t < 1:
            return "iou_thresholds", "numbers in (0, 1)", t
    keys = [threshold_key(t) for t in thresholds]
    if len(set(keys)) != len(keys):
        return "iou_thresholds", "distinct thresholds", thresholds
    known = set(class_names())
    classes = values["classes"]
    if not classes:
        return "classes", "at least one class", classes
    for name in classes:
        if not isinstance(name, str) or name not in known:
            return "classes", f"names from annotations/classes.csv ({', '.join(class_names())})", name
    if len(set(classes)) != len(classes):
        return "classes", "distinct class names", classes
    return None


@dataclass(frozen=True)
class EvalConfig:
    """What is evaluated: ``iou_thresholds`` (3D IoU, strict ``>``) and the ``classes`` (names of
    annotations/classes.csv, reported in this order). ``name`` + ``version`` identify the shipped file."""

    name: str
    version: int
    description: str
    iou_thresholds: tuple[float, ...]
    classes: tuple[str, ...]

    def __post_init__(self):
        object.__setattr__(self, "iou_thresholds", tuple(float(t) for t in self.iou_thresholds))
        object.__setattr__(self, "classes", tuple(self.classes))
        problem = _problem(dataclasses.asdict(self))
        if problem:
            field, expected, got = problem
            raise InputError(f"eval config field '{field}': expected {expected}, got {got!r}")

    def with_thresholds(self, thresholds) -> EvalConfig:
        """A copy with other IoU thresholds (the ``--iou`` override), validated."""
        return dataclasses.replace(self, iou_thresholds=tuple(thresholds))

    def serialize(self) -> dict:
        return {
            "name": self.name,
            "version": self.version,
            "description": self.description,
            "iou_thresholds": list(self.iou_thresholds),
            "classes": list(self.classes),
        }

    @classmethod
    def deserialize(cls, data, source: str = "<eval config>") -> EvalConfig:
        """Build from a dict; unknown or missing keys, wrong types, bad values: FormatError naming ``source``."""
        if not isinstance(data, dict):
            raise FormatError(source, None, "config", "a JSON object", type(data).__name__)
        unknown = sorted(set(data) - set(_FIELDS))
        if unknown:
            raise FormatError(source, None, unknown[0], f"only the keys {', '.join(_FIELDS)}", unknown[0])
        for key, kind in _FIELDS.items():
            if key not in data:
                raise FormatError(source, None, key, "the key to be present")
            value = data[key]
            if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
                raise FormatError(source, None, key, f"a JSON {kind.__name__}", value)
        problem = _problem(data)
        if problem:
            raise FormatError(source, None, *problem)
        return cls(**data)


def load_config(name_or_path: str | os.PathLike | None = None) -> EvalConfig:
    """Load a shipped config by name (``m3d2_indoor_v1``, the default) or a JSON file by path."""
    name_or_path = DEFAULT_CONFIG if name_or_path is None else name_or_path
    path = Path(name_or_path)
    if path.suffix != ".json":
        path = Path(str(resources.files("m3d2.eval").joinpath("configs").joinpath(f"{name_or_path}.json")))
        if not path.is_file():
            raise InputError(f"unknown eval config '{name_or_path}' (shipped: {', '.join(shipped_configs())})")
    elif not path.is_file():
        raise InputError(f"eval config file not found: {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise FormatError(path, e.lineno, "json", "valid JSON", e.msg) from e
    return EvalConfig.deserialize(data, source=str(path))


def shipped_configs() -> list[str]:
    """Names of the configs shipped in ``m3d2/eval/configs/``."""
    folder = resources.files("m3d2.eval").joinpath("configs")
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))
