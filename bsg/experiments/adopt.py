"""``--adopt``: finished records of the same experiment on a world and stores of other bytes take a run's key.

A committed record on a machine whose regenerated world and stores differ in the last bits (another CPU's floating
point) has other digests, so other keys, than the runs the table plans there; it is the same experiment when its
config, dataset and store kinds are equal, its world's identity (:func:`~bsg.experiments.identity.world_identity`;
a record without one: the same world digest) and its store identities (where the record has them) are the run's,
and for a finetuned run its pretraining is adopted (or equal) as the run's. The record then moves to the run's key,
its ``ablate.json`` says ``adopted`` (the old key and digests) and the table marks it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from bsg.experiments.identity import experiment, run_record, store_identity
from bsg.experiments.runs import NavRun, rel, run_state
from bsg.runtime.run import write_json


def _finished_records(root: Path) -> dict[str, list[tuple[Path, dict]]]:
    """The finished records under ``root`` (``runs/`` or ``pretrain/``) by :func:`experiment`: (folder, ablate.json)."""
    found: dict[str, list] = {}
    for path in sorted(root.glob("*/ablate.json")):
        if run_state(path.parent) == "finished":
            info = json.loads(path.read_text())
            found.setdefault(experiment(info), []).append((path.parent, info))
    return found


def _move(old: Path, info: dict, folder: Path, inputs: dict, paths: dict, world: str) -> None:
    """Move the record ``old`` (its ablate.json ``info``) to the run ``folder`` of ``inputs``: a new ablate.json
    that keeps the old key and digests under ``adopted``; run.json's ``init`` follows an adopted pretraining."""
    if folder.exists():  # an unfinished attempt of this run: the record replaces it
        shutil.rmtree(folder)
    old.rename(folder)
    adopted = {
        "from": old.name,
        "world": info["world"],
        "stores": info["stores"],
        **({"init": info["init"]} if "init" in info else {}),
    }
    write_json(folder / "ablate.json", {**run_record(inputs, paths, folder, world), "adopted": adopted})
    run_json = folder / "run.json"
    meta = json.loads(run_json.read_text())
    if isinstance(meta.get("init"), str) and "init" in info:  # the pretraining checkpoint it started from
        meta["init"] = meta["init"].replace(info["init"], inputs["init"])
        write_json(run_json, meta)


def adopt_records(specs: dict[str, NavRun], pretrains: dict, out: Path, world: str, move: bool = True,
                  echo=print) -> dict:  # fmt: skip
    """Each run of the plan that is not finished takes over a finished record under ``out`` (``runs/``,
    ``pretrain/``) that is the same experiment (see the module docstring); ``world`` this world's identity.
    Pretraining runs first. Returns {new key: old key}; ``move`` False (dry run) only counts."""
    moved: dict[str, str] = {}  # old key -> new key

    def take(folder: Path, inputs: dict, paths: dict, records: dict) -> None:
        if run_state(folder) == "finished" or not all(Path(v).exists() for v in paths.values()):
            return
        ids = {k: store_identity(v) for k, v in paths.items()}
        for old, info in records.get(experiment(inputs), []):
            if old.name in moved or ("init" in inputs and moved.get(info["init"], info["init"]) != inputs["init"]):
                continue
            same_world = (
                info["world_identity"] == world if "world_identity" in info else info["world"] == inputs["world"]
            )
            if not same_world or info.get("store_identities", ids) != ids:
                continue
            moved[old.name] = folder.name
            missing = [k.replace("_", " ") for k in ("world_identity", "store_identities") if k not in info]
            note = f" (the record predates {' and '.join(missing)})" if missing else ""
            echo(f"adopt {rel(old, out)} -> {rel(folder, out)}: the same experiment on stores of other bytes{note}")
            if move:
                _move(old, info, folder, inputs, paths, world)
            return

    pre_records = _finished_records(out / "pretrain")
    for _, paths, folder, inputs in pretrains.values():
        take(folder, inputs, paths, pre_records)
    records = _finished_records(out / "runs")
    for spec in specs.values():
        take(out / "runs" / spec.key, spec.inputs, spec.stores, records)
    return {new: old for old, new in moved.items()}
