"""Frozen-dataclass configs loaded from YAML, with type-checked dotted ``--set`` overrides.

A config is a frozen dataclass whose fields are sections (frozen dataclasses themselves); a YAML file holds some of
those sections. A key that is not a field is an error, and so is a value of the wrong type. Field annotations may be
``bool``, ``int``, ``float``, ``str``, ``tuple[...]`` and unions of those (``bool | str``); the first member of a
union that accepts the value wins.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from pathlib import Path

import yaml

from bsg.runtime.migrations import Schema
from m3d2.errors import FormatError, InputError

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
AMP_SETTINGS = (True, False, "auto", "fastest")  # what train.amp accepts (bsg.runtime.precision resolves it)
DEVICE_FORMS = "auto, cpu, cuda, cuda:N or mps"  # what train.device and --device accept (resolve_device checks them)


def is_device_name(name: str) -> bool:
    """Whether ``name`` has one of the :data:`DEVICE_FORMS` (whether this machine has it is
    :func:`bsg.runtime.distributed.resolve_device`'s question)."""
    index = name.removeprefix("cuda:")
    return name in ("auto", "cpu", "cuda", "mps") or (index != name and index.isdigit() and index.isascii())


def check(ok: bool, where: str, expected: str) -> None:
    """Raise the one-line config error ``config field 'where': expected ...`` unless ``ok``."""
    if not ok:
        raise InputError(f"config field '{where}': expected {expected}")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The ``train`` section every training run has: length, batch (per process), log / validation / checkpoint
    periods, seed, device, precision, a wall-clock budget and the plateau stop. The detector's and the navigator's
    sections derive from it with their own defaults and fields (:class:`bsg.det.config.TrainConfig`,
    :class:`bsg.navigator.config.TrainConfig`)."""

    max_steps: int = 1000
    batch_size: int = 8  # per process
    log_every: int = 50
    eval_every: int = 1000
    ckpt_every: int = 1000
    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda | cuda:N | mps (bsg.runtime.distributed.resolve_device)
    amp: bool | str = False  # bfloat16 autocast of the forward (losses stay float32): true, false, auto (a GPU's
    #   bfloat16, float32 on any CPU) or fastest (also a CPU's native bfloat16 when a probe shows it faster):
    #   bsg.runtime.precision
    max_minutes: float = 0.0  # wall-clock budget: stop at max_steps or after this many minutes of training (0: off)
    until_flat: int = 0  # from this step on, stop at the first validation whose best checkpoint lies in the first
    #   80 % of the steps so far: the curve has flattened (0: off; max_steps stays the cap). bsg.runtime.curve

    def __post_init__(self):
        for name in ("max_steps", "batch_size", "log_every", "eval_every", "ckpt_every"):
            check(getattr(self, name) >= 1, f"train.{name}", ">= 1")
        check(is_device_name(self.device), "train.device", DEVICE_FORMS)
        check(self.amp in AMP_SETTINGS, "train.amp", "true, false, auto or fastest")
        check(self.max_minutes >= 0, "train.max_minutes", ">= 0 (0: no time budget)")
        check(self.until_flat >= 0, "train.until_flat", ">= 0 (0: train to max_steps)")


def to_dict(cfg) -> dict:
    """A plain nested dict (lists instead of tuples): what checkpoints and ``config.yaml`` store."""

    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v

    return plain(dataclasses.asdict(cfg))


def to_yaml(cfg) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False, default_flow_style=None)


def from_dict(cls: type, data: dict, source: str = "<dict>"):
    """Build the config dataclass ``cls`` from a nested dict; unknown sections/keys and wrong types are errors."""
    if not isinstance(data, dict):
        raise FormatError(source, None, "<root>", "a mapping of sections", type(data).__name__)
    section_types = typing.get_type_hints(cls)
    unknown = set(data) - set(section_types)
    if unknown:
        raise FormatError(source, None, sorted(unknown)[0], f"one of the sections {', '.join(section_types)}")
    sections = {name: _build_section(tp, data.get(name) or {}, source, name) for name, tp in section_types.items()}
    return cls(**sections)


def _build_section(cls: type, values: dict, source: str, section: str):
    if not isinstance(values, dict):
        raise FormatError(source, None, section, "a mapping of fields", values)
    hints = typing.get_type_hints(cls)
    unknown = set(values) - set(hints)
    if unknown:
        raise FormatError(source, None, f"{section}.{sorted(unknown)[0]}", f"a field of {section}: {', '.join(hints)}")
    kwargs = {k: _coerce(v, hints[k], source, f"{section}.{k}") for k, v in values.items()}
    return cls(**kwargs)


def _coerce(value, tp, source: str, where: str):
    """Check ``value`` (parsed YAML) against the annotation ``tp``; ints are accepted for floats."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        expected = []
        for member in args:
            try:
                return _coerce(value, member, source, where)
            except FormatError as e:
                expected.append(e.expected)
        raise FormatError(source, None, where, ", or ".join(expected), value)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise FormatError(source, None, where, f"a list ({_type_name(tp)})", value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], source, where) for v in value)
        if len(value) != len(args):
            raise FormatError(source, None, where, f"a list of {len(args)} ({_type_name(tp)})", value)
        return tuple(_coerce(v, a, source, where) for v, a in zip(value, args))
    if tp is bool:
        if not isinstance(value, bool):
            raise FormatError(source, None, where, "true or false", value)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise FormatError(source, None, where, "an integer", value)
        return value
    if tp is float:
        if isinstance(value, str):  # PyYAML reads 1e-4 (no dot) as a string
            try:
                return float(value)
            except ValueError:
                raise FormatError(source, None, where, "a number", value) from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FormatError(source, None, where, "a number", value)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise FormatError(source, None, where, "a string", value)
        return value
    raise TypeError(f"unsupported config annotation {tp!r} for {where}")  # a programming error, not input


def _type_name(tp) -> str:
    return tp.__name__ if isinstance(tp, type) and not isinstance(tp, types.GenericAlias) else str(tp)


def resolve_config_path(path: str | os.PathLike) -> Path:
    """``path`` as given, or a name of a config shipped in ``bsg/configs`` (``det_demo`` or ``det_demo.yaml``)."""
    p = Path(path)
    if p.exists():
        return p
    for candidate in (CONFIG_DIR / p.name, CONFIG_DIR / f"{p.name}.yaml"):
        if candidate.exists():
            return candidate
    raise InputError(f"config file not found: {path} (nor a shipped config in {CONFIG_DIR})")


def load_config(cls: type, path: str | os.PathLike | None = None, overrides: typing.Sequence[str] = ()):
    """Read a YAML config of ``cls`` (defaults when ``path`` is None) and apply ``section.key=value`` overrides.

    Override values are parsed as YAML (``8``, ``0.5``, ``true``, ``[128, 160]``) and type-checked.
    """
    data: dict = {}
    source = "<defaults>"
    if path is not None:
        p = resolve_config_path(path)
        source = str(p)
        try:
            data = yaml.safe_load(p.read_text()) or {}
        except yaml.YAMLError as e:
            raise FormatError(p, None, "<yaml>", "valid YAML", str(e).splitlines()[0]) from e
    return apply_overrides(from_dict(cls, data, source), overrides)


def apply_overrides(cfg, overrides: typing.Sequence[str]):
    """Return ``cfg`` with each ``section.key=value`` applied (same checks as a YAML file)."""
    data = to_dict(cfg)
    for item in overrides:
        key, sep, raw = item.partition("=")
        parts = key.strip().split(".")
        if not sep or len(parts) != 2:
            raise InputError(f"--set {item!r}: expected section.key=value, e.g. model.num_z=8")
        section, name = parts
        if section not in data or name not in data[section]:
            raise InputError(f"--set {item!r}: unknown config field '{key}'")
        try:
            data[section][name] = yaml.safe_load(raw)
        except yaml.YAMLError as e:
            raise InputError(f"--set {item!r}: value is not valid YAML") from e
    try:
        return from_dict(type(cfg), data, "--set")
    except FormatError as e:
        raise InputError(str(e)) from e


def run_config(cls: type, config: str | None, overrides: typing.Sequence[str], out: str | os.PathLike, resume: bool,
               kind: str, shipped: str, schema: Schema | None = None):
    """The config of a training command: ``--config`` with ``--set``, or, with ``--resume`` and no ``--config``,
    the one stored in ``out/last.pt`` (checkpoint ``kind``; upgraded by ``schema``, see
    :mod:`bsg.runtime.migrations`) with ``--set`` applied; ``shipped`` names the configs the error message
    suggests."""
    if config:
        return load_config(cls, config, overrides)
    if resume:
        from bsg.runtime.checkpoint import load_checkpoint

        ckpt = Path(out) / "last.pt"
        saved = load_checkpoint(ckpt, kind=kind)["config"]
        saved = schema.upgrade(saved) if schema else saved
        return apply_overrides(from_dict(cls, saved, str(ckpt)), overrides)
    raise InputError(f"--config is required (a YAML file or {shipped}) unless --resume is given")
