"""The official navigation submission format (what the R2R / REVERIE / R4R evaluators read).

``[{"instr_id": str, "trajectory": [[viewpoint, heading_rad, elevation_rad], ...], "predObjId": int}, ...]``;
``predObjId`` only for REVERIE. The trajectory starts at the start viewpoint and consecutive distinct viewpoints
are joined by nav-graph edges (checked by :mod:`bsg.nav.evaluate`, which knows the graphs).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

from m3d2.errors import FormatError
from m3d2.io.atomic import write_text_atomic
from m3d2.io.text import is_finite_number, load_json


@dataclass(frozen=True)
class Prediction:
    """One submitted trajectory: ``(viewpoint, heading, elevation)`` triples (radians) and, for REVERIE, the
    predicted object id."""

    instr_id: str
    trajectory: tuple[tuple[str, float, float], ...]
    pred_obj_id: int | None = None

    @property
    def viewpoints(self) -> list[str]:
        return [vp for vp, _, _ in self.trajectory]


_is_number = is_finite_number


def _parse_step(path, where: str, step) -> tuple[str, float, float]:
    if not (isinstance(step, list) and len(step) == 3 and isinstance(step[0], str) and step[0]
            and _is_number(step[1]) and _is_number(step[2])):
        raise FormatError(path, None, where, "[viewpoint, heading, elevation]", step)
    return step[0], float(step[1]), float(step[2])


def _parse_obj_id(path, where: str, value) -> int:
    """An object id given as an integer or a decimal string (DUET writes either)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, str) and len(value) <= 30 and value.strip().lstrip("-").isdigit():
        return int(value)
    raise FormatError(path, None, where, "an integer object id", value)


def parse_submission(data, source: str | os.PathLike = "<submission>", *, objects: bool = False) -> list[Prediction]:
    """Validate decoded submission JSON; with ``objects`` every entry must carry ``predObjId``.

    Errors name ``source``, the entry index, its instruction id and the field; an instruction id given twice is
    an error.
    """
    if not isinstance(data, list):
        raise FormatError(source, None, "root", "a JSON array of {instr_id, trajectory}", type(data).__name__)
    out: list[Prediction] = []
    seen: dict[str, int] = {}
    for i, entry in enumerate(data):
        if not isinstance(entry, dict):
            raise FormatError(source, None, f"[{i}]", "an object", type(entry).__name__)
        instr_id = entry.get("instr_id")
        if not isinstance(instr_id, str) or not instr_id:
            raise FormatError(source, None, f"[{i}].instr_id", "a string", instr_id)
        if instr_id in seen:
            raise FormatError(source, None, f"[{i}].instr_id", f"each instruction once (also entry {seen[instr_id]})",
                              instr_id)
        seen[instr_id] = i
        traj = entry.get("trajectory")
        where = f"[{i}].trajectory (instr_id {instr_id})"
        if not isinstance(traj, list) or not traj:
            raise FormatError(source, None, where, "a non-empty list of [viewpoint, heading, elevation]", traj)
        steps = tuple(_parse_step(source, f"{where}[{k}]", step) for k, step in enumerate(traj))
        obj = None
        if objects:
            if "predObjId" not in entry:
                raise FormatError(source, None, f"[{i}].predObjId (instr_id {instr_id})",
                                  "the predicted object id (REVERIE)")
            obj = _parse_obj_id(source, f"[{i}].predObjId (instr_id {instr_id})", entry["predObjId"])
        out.append(Prediction(instr_id, steps, obj))
    return out


def read_submission(path: str | os.PathLike, *, objects: bool = False) -> list[Prediction]:
    """Read and validate a submission file (see :func:`parse_submission`)."""
    return parse_submission(load_json(path, "submission file"), path, objects=objects)


def write_submission(path: str | os.PathLike, entries: list[dict]) -> None:
    """Write submission entries (one per line, in the given order), atomically."""
    lines = [json.dumps(e, allow_nan=False) for e in entries]
    write_text_atomic(path, "[\n" + ",\n".join(lines) + ("\n" if lines else "") + "]\n")
