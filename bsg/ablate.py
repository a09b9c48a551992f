"""The paper's navigation ablations (Tables 4-10 of ``paper/bsg-iccv2023.tex``) beside the paper's rows.

A table is a list of :class:`Row` (a name, navigator ``--set`` overrides, which BEV store it reads, the paper's
row). Every (row, seed) is one content-addressed navigator run ``DIR/runs/<key>``, ``key`` the hash of the resolved
:class:`~bsg.navigator.config.NavConfig` (``train.threads`` left out: it does not change what is computed), the
dataset, a digest of the world's task and connectivity files and a digest of every store the run reads (see
:func:`store_digest`), so a row shared between tables (the full model with the default switches is row 4 of
``components``, ``|Omega^n| = 9``, ``w/ BEV updating`` and the full decision space) is one folder, computed once::

    DIR/runs/<key>/                   train-nav run folder (config.yaml, run.json, last.pt, best.pt, log.jsonl, ...)
    DIR/runs/<key>/ablate.json        what the key hashes: config, dataset, world and store digests, store paths
    DIR/runs/<key>/submission/<split>.json   ``bsg navigate`` with best.pt (last.pt when no validation improved)
    DIR/runs/<key>/eval/<split>.json  ``bsg eval-nav``'s mean metrics (fractions, metres)
    (``<split>-shuffled.json`` for both when the instructions are shuffled, the vision-only probe)
    DIR/det/runs/<key>/               detector tables: a ``bsg det-table`` run (train, m3d2 eval, BEV store)
    DIR/det/runs/<key>/over/<digest>/ with ``det_shards``: that detector over the navigation build (eval, BEV store)
    DIR/det/untrained/<key>/bev_store the ``w/o detection`` store: an untrained detector's BEV encoder
    DIR/det/stores/<digest>/          ``bev-stores``: a given store's detector scored (predictions/, eval/)
    DIR/pretrain/<key>/               the pretraining table: a ``bsg pretrain`` run its pretrained row starts from
    DIR/<table>.md, DIR/<table>.json, DIR/<table>.png

Every step is skipped when its output is complete: training when ``run.json`` says ``finished`` (resumed from
``last.pt`` when it is there and not finished), navigation when the submission exists, the evaluation when its JSON
exists (each written atomically, in this order). A run that differs from a finished one of the same folder only by
a larger ``train.max_steps``, under a constant rate after warm-up, grows from it (:func:`shorter_run`): a copy of
that run resumed to the new step count, which gives exactly the log and weights of training it from the start;
its ``ablate.json`` names the run it grew from (``grown_from``).

The detector tables (``bev-models``, ``z``, ``targets``) run each detector variant of :mod:`bsg.det.table` (its
content-addressed runs and resumable steps, under ``DIR/det``) and then the full navigator on that variant's BEV
store; one row holds the detection mAP / mAR and the navigation scores. With ``det_shards`` (``--det-shards``) the
detectors train on another build than the navigation world's ``--shards`` (a larger world; their keys are
``bsg det-table``'s on that build, so its finished runs, copied or hard-linked into ``DIR/det/runs``, are reused):
the row's detection scores are the detector's on that build's split, as in the detector's own table, and each
detector is also scored on the same split of ``--shards`` and its BEV store extracted over every viewpoint of it
(:func:`bsg.det.table.extract_over`), the store its navigator runs read. ``bev-stores`` takes the stores instead
(``--bev-store NAME=PATH``, detectors trained elsewhere, at any budget): one full-model row per store, and with
``--shards`` the detector named in each store's ``meta.json`` scored on the same split of that build, under
``DIR/det/stores/<store digest>/`` (``predictions/``, ``eval/``). Its runs are the runs of the other tables on the
same store (same keys), so finished ones are reused.

``w/o detection`` (Table 4, row 3): the paper's BEV encoder trained by navigation only is not possible here, because
the navigator reads stores and never runs (or imports) the detector. The row reads the store of an *untrained*
detector instead: the BEV encoder (and its image backbone) of the detector config at its random initialisation,
``torch.manual_seed(train.seed)``, extracted over every viewpoint of ``--shards``: the same architecture and grid,
no detection training. It measures what the detection objective adds to a fixed encoder, not what a jointly
trained encoder would reach.

The navigator runs in this process (``train``, ``navigate``, ``evaluate`` directly), or, with ``jobs > 1``, in a
pool of ``jobs`` processes, each run with ``train.threads=1``. The detector steps always run in this process.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from bsg.features.identity import PROVENANCE_FIELDS, store_digest, store_identity
from bsg.nav.data import get_spec
from bsg.navigator.config import NavConfig, apply_overrides, to_dict, to_yaml
from bsg.navigator.engine import train as train_nav
from bsg.navigator.navigate import navigate
from bsg.navigator.stores import match_checkpoint, open_stores
from bsg.runtime.checkpoint import load_checkpoint
from bsg.runtime.curve import NAV_CURVES, plot_learning_curve
from bsg.runtime.distributed import resolve_device
from bsg.runtime.identity import NAV_KEY_NEUTRAL, file_fingerprint, without_neutral
from bsg.runtime.run import provenance_path, update_json, write_json, write_table_files
from bsg.runtime.trainer import resume_free
from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic

DATASETS = ("r2r", "reverie")
NAV_METRICS = {"r2r": ("sr", "spl"), "reverie": ("sr", "spl", "rgs", "rgspl")}
DET_METRICS = ("mAP@0.25", "mAR@0.25", "mAP@0.50", "mAR@0.50")
NAV_DET_METRICS = ("mAP@0.25", "mAR@0.25", "mAP@0.50")  # the markdown's one column of the detectors on the nav world
LABELS = {"sr": "SR", "spl": "SPL", "rgs": "RGS", "rgspl": "RGSPL"}
BUDGETS = {"small": ("nav_demo", "det_demo", "pretrain_demo"), "paper": ("nav_paper", "det_paper", "pretrain_paper")}
DET_TABLES = {"bev-models": "view-transformers", "z": "z", "targets": "targets"}  # ours -> bsg.det.table's


@dataclass(frozen=True)
class Row:
    """One row: navigator ``overrides`` on the base config; ``bev`` which BEV store it reads (``given``: ``--bev``;
    ``untrained``: an untrained detector's, see the module docstring; ``variant``: the detector variant ``det``'s);
    ``paper`` the paper's numbers per dataset (fractions), with ``det`` (mAP / mAR @0.50) for detector rows."""

    name: str
    overrides: tuple[str, ...] = ()
    paper: dict = field(default_factory=dict)
    bev: str = "given"
    det: object = None  # a bsg.det.table.Variant for the detector tables
    note: str = ""
    init: str = ""  # "pretrain": finetuned from a ``bsg pretrain`` run (the pretraining table)

    @property
    def probe(self) -> bool:
        """A detector table's variant the paper has no row of: it runs only when ``--rows`` names it."""
        return self.det is not None and not self.det.paper


def _paper(reverie: tuple[float, float, float], r2r: tuple[float, float], note: str = "") -> dict:
    """The paper's row from its percentages: REVERIE (SR, SPL, RGS), R2R (SR, SPL); stored as fractions."""
    row = {
        "reverie": {k: round(v / 100, 6) for k, v in zip(("sr", "spl", "rgs"), reverie)},
        "r2r": {k: round(v / 100, 6) for k, v in zip(("sr", "spl"), r2r)},
    }
    return row | ({"note": note} if note else {})


_FULL = _paper((52.12, 35.59, 35.36), (73.73, 62.33))
_BASIC = _paper((46.98, 33.73, 32.15), (71.52, 60.36))
_STAR = (
    "paper row 4*: uniform weights with the grid-level decision only (its check marks); the text compares it "
    "with the full model"
)
_BOTH_UNIFORM = (
    "not in the paper: uniform weights with both decision spaces, the other reading of row 4* (the "
    "text's 'Gaussian vs uniform' compares row 4* with the full model, row 5)"
)

_LEARNED = (
    "not in the paper: the full model with W_f and the branch weight learned per step from the fused encoders' "
    "stop tokens (policy.fusion=learned, DUET's dynamic fusion), starting at the paper's 0.5 and 0.7"
)

NAV_TABLES: dict[str, dict] = {
    "components": {
        "source": "Table 4 (table:Component), val unseen",
        "rows": (
            Row("basic agent", ("policy.branch=pano",), _BASIC),
            Row("BSG branch only", ("policy.branch=bsg",), _paper((39.03, 25.73, 25.09), (65.56, 52.21))),
            Row(
                "w/o detection",
                (),
                _paper((49.25, 32.44, 33.21), (72.65, 60.20)),
                bev="untrained",
                note="the BEV store of an untrained detector (random initialisation, fixed seed): the navigator "
                "cannot train the BEV encoder, it reads stores only",
            ),
            Row("full model", (), _FULL),
        ),
    },
    "neighbourhood": {
        "source": "Table 5 (table:neighborhood), val unseen",
        "rows": (
            Row("Omega^n=4", ("policy.node_cells=4",), _paper((51.33, 34.34, 34.86), (72.89, 62.07))),
            Row("Omega^n=9", ("policy.node_cells=9",), _FULL),
            Row("Omega^n=16", ("policy.node_cells=16",), _paper((51.71, 34.11, 34.54), (73.26, 61.99))),
        ),
    },
    "bev-update": {
        "source": "Table 6 (table:gridnode), val unseen",
        "rows": (
            Row("w/o BEV updating", ("policy.bev_update=false",), _paper((50.30, 34.05, 35.05), (72.29, 60.77))),
            Row("w/ BEV updating", ("policy.bev_update=true",), _FULL),
        ),
    },
    "pretraining": {
        "source": "not a table of the paper: its every row is pretrained (sec. 3.3); the issue's with / without",
        "rows": (
            Row("from scratch", (), {}, note="the paper reports no row without pretraining"),
            Row("pretrained", (), _FULL, init="pretrain"),
        ),
    },
    "decision": {
        "source": "Table 7 (table:decisionspace), val unseen",
        "rows": (
            Row("basic agent", ("policy.branch=pano",), _BASIC),
            Row("graph only", ("policy.decision=graph",), _paper((50.18, 33.94, 33.66), (73.02, 60.76))),
            Row("grid only", ("policy.decision=grid",), _paper((48.25, 34.34, 34.02), (72.79, 61.54))),
            Row(
                "grid only, uniform*",
                ("policy.decision=grid", "policy.pooling=uniform"),
                _paper((51.27, 34.56, 35.20), (73.10, 61.88), _STAR),
            ),
            Row("both, uniform", ("policy.decision=both", "policy.pooling=uniform"), {}, note=_BOTH_UNIFORM),
            Row("full model (both, gaussian)", ("policy.decision=both", "policy.pooling=gaussian"), _FULL),
            Row("both, learned fusion", ("policy.fusion=learned",), {}, note=_LEARNED),
        ),
    },
}

# The detector tables: navigation numbers per detector variant (bsg.det.table.TABLES), the detection row from there.
_DET_NAV = {
    "bev-models": {
        "LSS": _paper((50.83, 34.43, 33.19), (72.25, 61.30)),
        "BEVDepth": _paper((51.06, 34.35, 34.13), (72.77, 61.38)),
        "BEVFormer": _FULL,
    },
    "z": {
        "Z=2": _paper((51.49, 35.07, 36.27), (72.81, 60.50)),
        "Z=4": _FULL,
        "Z=8": _paper((50.98, 33.56, 35.34), (72.30, 60.44)),
    },
    "targets": {
        "OBB": _paper((52.12, 35.59, 35.36), (74.0, 62.0), "R2R as printed: 74 / 62 (integers)"),
        "AABB": _paper((49.25, 32.44, 34.14), (73.0, 60.0), "R2R as printed: 73 / 60 (integers)"),
    },
}
_DET_SOURCE = {
    "bev-models": "Table 8 (table:bevmodels), val unseen",
    "z": "Table 9 (table:bevpoint), val unseen",
    "targets": "Table 10 (table:OBB), val unseen",
}
# The full model on BEV stores the user gives (``--bev-store NAME=PATH``): detectors trained elsewhere, compared by
# what they give the navigator; the paper's Table 8 asks the same with its three view transformers.
BEV_STORES = "bev-stores"
_STORES_SOURCE = (
    "not a table of the paper: the full model on each given BEV store; the paper's Table 8 asks the same question "
    "(does a better BEV detector make a better navigator?) with its view transformers"
)
TABLES = (*NAV_TABLES, *DET_TABLES, BEV_STORES)


def table_rows(table: str, bev_stores: dict[str, str] | None = None) -> tuple[tuple[Row, ...], str]:
    """The rows of ``table`` and the paper table they come from; ``bev-stores`` has one full-model row per entry
    of ``bev_stores`` (name -> BEV store), in their order."""
    if table == BEV_STORES:
        if not bev_stores:
            raise InputError(f"--table {BEV_STORES}: needs --bev-store NAME=PATH, one per row")
        return tuple(Row(name, (), {}, bev="store") for name in bev_stores), _STORES_SOURCE
    if bev_stores:
        raise InputError(f"--bev-store: only for --table {BEV_STORES} (the rows of {table} are fixed)")
    if table in NAV_TABLES:
        return NAV_TABLES[table]["rows"], NAV_TABLES[table]["source"]
    if table not in DET_TABLES:
        raise InputError(f"--table {table}: unknown (choose from {', '.join(TABLES)})")
    from bsg.experiments.det_table import TABLES as DET_VARIANTS

    rows = []
    for v in DET_VARIANTS[DET_TABLES[table]]:
        paper = dict(_DET_NAV[table].get(v.name, {}))  # {}: a variant the paper has no row of
        if v.paper:
            paper["det"] = {k: x for k, x in v.paper.items() if k in DET_METRICS}
            if v.paper.get("note"):
                paper["note"] = "; ".join(filter(None, [paper.get("note"), v.paper["note"]]))
        rows.append(Row(v.name, (), paper, bev="variant", det=v))
    return tuple(rows), _DET_SOURCE[table]


# -- digests and keys ------------------------------------------------------------------------------------------------
def _world_files(root: Path, dataset: str) -> list[Path]:
    """The dataset's task files (``tasks/<PREFIX>_*.json``, ``BBoxes.json``) and the connectivity files."""
    prefix = get_spec(dataset).file_prefix
    files = sorted((root / "tasks").glob(f"{prefix}_*.json")) + sorted((root / "connectivity").glob("*.json"))
    if (root / "tasks" / "BBoxes.json").exists():
        files.append(root / "tasks" / "BBoxes.json")
    return files


def world_digest(data: str | os.PathLike, dataset: str) -> str:
    """sha256 over the dataset's task files (``tasks/<PREFIX>_*.json``, ``BBoxes.json``) and the connectivity files."""
    root = Path(data)
    h = hashlib.sha256()
    for p in _world_files(root, dataset):
        h.update(f"{p.relative_to(root).as_posix()}\0{file_fingerprint(p)}\0".encode())
    return h.hexdigest()


WORLD_DIGITS = 9  # significant digits of every number in world_identity


def world_identity(data: str | os.PathLike, dataset: str) -> str:
    """What :func:`world_digest` hashes, parsed, with every float rounded to :data:`WORLD_DIGITS` significant digits:
    the same world written on another CPU (measured: the benchmark world on an Intel Ice Lake Xeon has other task and
    connectivity bytes than on the AMD EPYCs, and the same forward baseline to every digit: last-bit differences of
    floating-point results between instruction sets) has the same identity. ``--adopt`` compares it."""

    def rounded(text: str) -> str:
        return f"{float(text):.{WORLD_DIGITS}g}"

    root = Path(data)
    h = hashlib.sha256()
    for p in _world_files(root, dataset):
        content = json.dumps(json.loads(p.read_text(), parse_float=rounded), sort_keys=True)
        h.update(f"{p.relative_to(root).as_posix()}\0{content}\0".encode())
    return h.hexdigest()


KEY_NEUTRAL = NAV_KEY_NEUTRAL  # the navigator config fields left out of a run's key at their former value


def key_inputs(cfg, dataset: str, world: str, stores: dict[str, str], init: str | None = None) -> dict:
    """What a navigator (or pretraining) run's key hashes (``train.threads`` left out: an execution setting; the
    fields of :data:`KEY_NEUTRAL` left out at their old value); ``init`` the key of the pretraining run it starts
    from, when it does."""
    config = to_dict(cfg)
    config["train"] = {k: v for k, v in config["train"].items() if k != "threads"}
    config = without_neutral(config, KEY_NEUTRAL)
    inputs = {"config": config, "dataset": dataset, "world": world, "stores": dict(sorted(stores.items()))}
    return inputs | ({"init": init} if init else {})


def nav_key(cfg, dataset: str, world: str, stores: dict[str, str], init: str | None = None) -> str:
    """16 hex digits naming the run of ``cfg`` on ``dataset`` of the world with digest ``world`` reading the stores
    with digests ``stores`` (name -> digest), started from the pretraining run with key ``init`` (if any)."""
    blob = json.dumps(key_inputs(cfg, dataset, world, stores, init), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def pretrain_config(pre_base, cfg: NavConfig, index: int, pre_seeds: int):
    """The pretraining config of navigator seed ``index``: ``pre_base`` with the navigator's model and policy (so
    that ``--init`` loads strictly) and ``train.seed`` = base seed + ``index mod pre_seeds``."""
    return replace(
        pre_base,
        model=cfg.model,
        policy=cfg.policy,
        train=replace(pre_base.train, seed=pre_base.train.seed + index % pre_seeds),
    )


def run_record(inputs: dict, stores: dict[str, str], folder: Path, world: str) -> dict:
    """A run's ``ablate.json``: what its key hashes (``inputs``), where the stores were (relative to the run), their
    identities (:func:`store_identity`) and the world's identity ``world`` (:func:`world_identity`): what ``--adopt``
    compares, not part of the key."""
    return {
        **inputs,
        "store_paths": {k: provenance_path(v, folder) for k, v in stores.items()},
        "store_identities": {k: store_identity(v) for k, v in stores.items()},
        "world_identity": world,
    }


def pretrain_stores(dataset: str, bev, pano, objects) -> dict[str, str]:
    """The stores pretraining reads: BEV and panoramic, and the object store whenever given (MRC's labels on every
    dataset, the object tokens on REVERIE)."""
    return {k: str(v) for k, v in (("bev", bev), ("pano", pano), ("objects", objects)) if v}


def complete_pretrain_run(pre_cfg, data: str, dataset: str, stores: dict[str, str], folder: Path, inputs: dict,
                          world: str, progress: bool = False) -> bool:  # fmt: skip
    """Pretrain (or resume) ``pre_cfg`` into ``folder`` unless it is finished; whether it trained now. ``world``: the
    world's identity, for its ``ablate.json``."""
    from bsg.navigator.pretrain import pretrain

    state = run_state(folder)
    if state == "finished":
        return False
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "ablate.json", run_record(inputs, stores, folder, world))
    summary = pretrain(
        pre_cfg,
        data,
        dataset,
        open_stores(stores.get("bev"), stores.get("pano"), stores.get("objects")),
        folder,
        resume=state == "partial",
        store_paths=stores,
        progress=progress,
        echo=print if progress else lambda s: None,
    )
    if not summary.get("finished"):
        raise InputError(f"{folder}: pretraining stopped by {summary.get('stopped_by')}, not finished")
    return True


def row_configs(base: NavConfig, row: Row, seeds: int) -> list[NavConfig]:
    """The resolved config of each seed: ``base`` + ``row.overrides`` + ``train.seed = base seed + i``."""
    s0 = base.train.seed
    return [apply_overrides(base, [*row.overrides, f"train.seed={s0 + i}"]) for i in range(seeds)]


def needed_stores(cfg: NavConfig, dataset: str, bev, pano, objects) -> dict[str, str]:
    """The stores a run reads: BEV for the BSG branch, panoramic for the panoramic one, objects on REVERIE."""
    b = cfg.policy.branch
    stores = {
        "bev": bev if b in ("full", "bsg") else None,
        "pano": pano if b in ("full", "pano") else None,
        "objects": objects if get_spec(dataset).object_goal else None,
    }
    return {k: str(v) for k, v in stores.items() if v}


# -- one navigator run -----------------------------------------------------------------------------------------------
@dataclass
class NavSteps:
    """How many times each step ran (not skipped): navigator trainings, navigations, evaluations; detector steps
    (``bsg.det.table.Steps``) and untrained BEV stores."""

    trained: int = 0
    navigated: int = 0
    evaluated: int = 0
    det: object = None
    untrained: int = 0
    pretrained: int = 0

    def add(self, other: NavSteps) -> None:
        self.trained += other.trained
        self.navigated += other.navigated
        self.evaluated += other.evaluated


@dataclass(frozen=True)
class NavRun:
    """A planned navigator run: its key, config and the stores it reads (name -> path)."""

    key: str
    cfg: NavConfig
    stores: dict
    inputs: dict
    init: str | None = None  # the pretraining checkpoint it starts from (train-nav --init)
    world: str = ""  # the world's identity (world_identity), recorded in its ablate.json; set before it trains


def run_state(run: Path) -> str:
    """``finished`` | ``partial`` (a last.pt to resume) | ``missing``."""
    path = run / "run.json"
    if path.exists() and json.loads(path.read_text()).get("finished"):
        return "finished"
    return "partial" if (run / "last.pt").exists() else "missing"


RECORD_EXTRA = ("store_paths", "store_identities", "world_identity", "grown_from")  # ablate.json beyond the inputs


def _without_steps(inputs: dict) -> dict:
    config = {**inputs["config"], "train": {k: v for k, v in inputs["config"]["train"].items() if k != "max_steps"}}
    return {**inputs, "config": config}


def shorter_run(inputs: dict, runs: Path) -> Path | None:
    """The finished run under ``runs`` that the run of ``inputs`` continues, or None: the longest one whose inputs
    differ only by a smaller ``train.max_steps`` (a multiple of ``eval_every`` and ``log_every``, so that its last
    validation and log line are ones the longer run makes too), stopped by its step count, with a ``last.pt``, under a
    constant rate after warm-up (``optim.min_lr_ratio`` 1). Its steps are then the first steps of the longer run,
    exactly: the trainer resumes a run with a larger ``max_steps`` only under such a rate
    (:func:`bsg.runtime.trainer.resume_free`)."""
    config = inputs["config"]
    if "train.max_steps" not in resume_free(config) or not runs.is_dir():
        return None
    target, same, best = config["train"]["max_steps"], _without_steps(inputs), None
    for record in sorted(runs.glob("*/ablate.json")):
        folder = record.parent
        info = json.loads(record.read_text())
        theirs = {k: v for k, v in info.items() if k not in RECORD_EXTRA}
        steps = theirs.get("config", {}).get("train", {}).get("max_steps")
        if not isinstance(steps, int) or steps >= target or set(theirs) != set(inputs):
            continue
        if steps % config["train"]["eval_every"] or steps % config["train"]["log_every"]:
            continue  # its end validation or log line is one the longer run would not make
        if _without_steps(theirs) != same or not (folder / "last.pt").exists():
            continue
        run = json.loads((folder / "run.json").read_text()) if (folder / "run.json").exists() else {}
        if run.get("finished") and run.get("stopped_by") == "max_steps" and (best is None or steps > best[0]):
            best = (steps, folder)
    return best[1] if best else None


def grow_run(source: Path, run: Path) -> None:
    """Start ``run`` as a copy of the finished shorter run ``source`` (checkpoints, log, vocabulary; not its
    navigation or scores), marked unfinished so that it resumes from ``source``'s last step. What ``run`` held is
    replaced: it has no checkpoint (a run stopped before its first), so nothing of it could be resumed."""
    tmp = run.with_name(run.name + ".growing")
    for folder in (tmp, run):
        if folder.exists():
            shutil.rmtree(folder)
    shutil.copytree(source, tmp, ignore=shutil.ignore_patterns("eval", "submission", "ablate.json"))
    update_json(tmp / "run.json", finished=False)
    tmp.rename(run)


def checkpoint_of(run: Path) -> Path:
    """best.pt (selected on the validation split), else last.pt."""
    return run / "best.pt" if (run / "best.pt").exists() else run / "last.pt"


def _experiment(inputs: dict) -> str:
    """What ``--adopt`` compares between a run and a record: the key's inputs without the store digests (their kinds
    stay) and without the pretraining key (compared through the adopted pretraining runs)."""
    same = {k: inputs[k] for k in ("config", "dataset")}
    return json.dumps({**same, "stores": sorted(inputs["stores"]), "pretrained": "init" in inputs}, sort_keys=True)


def adopt_records(specs: dict, pretrains: dict, out: Path, world: str, move: bool = True, echo=print) -> dict:
    """``--adopt``: each run of the plan that is not finished takes over a finished record under ``out`` (``runs/``,
    ``pretrain/``) that is the same experiment on a world and stores of other bytes: equal config, dataset and store
    kinds, the world's identity ``world`` (:func:`world_identity`; a record without one: the same world digest),
    equal store identities (:func:`store_identity`) where the record has them, and for a finetuned run the record's
    pretraining adopted (or equal) as this run's. That is a committed record on a machine whose regenerated world and
    stores differ in the last bits (another CPU's floating point): the record moves to the run's key, its
    ``ablate.json`` says ``adopted`` (the old key and digests) and the table marks it. Pretraining runs first.
    Returns {new key: old key}; ``move`` False (dry run) only counts."""
    moved: dict[str, str] = {}  # old key -> new key

    def index(root: Path) -> dict[str, list]:
        found: dict[str, list] = {}
        for path in sorted(root.glob("*/ablate.json")):
            if run_state(path.parent) == "finished":
                info = json.loads(path.read_text())
                found.setdefault(_experiment(info), []).append((path.parent, info))
        return found

    def take(folder: Path, inputs: dict, paths: dict, records: dict) -> None:
        if run_state(folder) == "finished" or not all(Path(v).exists() for v in paths.values()):
            return
        ids = {k: store_identity(v) for k, v in paths.items()}
        for old, info in records.get(_experiment(inputs), []):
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
            echo(f"adopt {_rel(old, out)} -> {_rel(folder, out)}: the same experiment on stores of other bytes{note}")
            if move:
                if folder.exists():  # an unfinished attempt of this run: the record replaces it
                    shutil.rmtree(folder)
                old.rename(folder)
                adopted = {
                    "from": old.name,
                    "world": info["world"],
                    "stores": info["stores"],
                    **({"init": info["init"]} if "init" in info else {}),
                }
                record = {**run_record(inputs, paths, folder, world), "adopted": adopted}
                write_json(folder / "ablate.json", record)
                run_json = folder / "run.json"
                meta = json.loads(run_json.read_text())
                if isinstance(meta.get("init"), str) and "init" in info:  # the pretraining checkpoint it started from
                    meta["init"] = meta["init"].replace(info["init"], inputs["init"])
                    write_json(run_json, meta)
            return

    pre_records = index(out / "pretrain")
    for _, paths, folder, inputs in pretrains.values():
        take(folder, inputs, paths, pre_records)
    records = index(out / "runs")
    for spec in specs.values():
        take(out / "runs" / spec.key, spec.inputs, spec.stores, records)
    return {new: old for old, new in moved.items()}


def _learning_curve(run: Path) -> None:
    """The run's learning_curve.png, as train-nav writes it (drawn once, from log.jsonl)."""
    if (run / "log.jsonl").exists() and not (run / "learning_curve.png").exists():
        plot_learning_curve(run / "log.jsonl", run / "learning_curve.png", curves=NAV_CURVES)


def scored_name(split: str, instructions: str = "given") -> str:
    """The name of a run's submission and scores (and the suffix of a table's files) on ``split``: the split, with
    ``-shuffled`` when the episodes read shuffled instructions (:func:`bsg.nav.data.shuffle_instructions`)."""
    return split if instructions == "given" else f"{split}-{instructions}"


def _unscorable(run: Path, split: str) -> InputError:
    """The error of a finished run that must navigate ``split`` but holds no checkpoint."""
    return InputError(
        f"{run}: finished but has no best.pt or last.pt (a record restored without checkpoints?), so {split} "
        "cannot be scored; remove the folder to retrain it"
    )


def complete_nav_run(
    spec: NavRun,
    data: str,
    dataset: str,
    out: str | os.PathLike,
    split: str = "val_unseen",
    progress: bool = False,
    instructions: str = "given",
) -> tuple[dict, NavSteps]:
    """Train (or resume), navigate ``split`` and score it in ``out/runs/<key>``, skipping complete steps; returns
    eval-nav's mean metrics and the step counts. ``instructions="shuffled"``: the navigation reads another path's
    instructions (the vision-only probe), scored under ``<split>-shuffled``."""
    run = Path(out) / "runs" / spec.key
    steps = NavSteps()
    quiet = {"progress": progress, "echo": (print if progress else lambda s: None)}
    name = scored_name(split, instructions)
    sub = run / "submission" / f"{name}.json"
    scores = run / "eval" / f"{name}.json"
    if scores.exists():
        _learning_curve(run)
        return json.loads(scores.read_text())["summary"], steps
    state, grown = run_state(run), None
    if state == "missing":
        source = shorter_run(spec.inputs, run.parent)
        if source is not None:
            grow_run(source, run)
            state, grown = "partial", source.name
    if state != "finished":
        if grown is None and (run / "ablate.json").exists():  # a grown run interrupted: it still grew from there
            grown = json.loads((run / "ablate.json").read_text()).get("grown_from")
        run.mkdir(parents=True, exist_ok=True)
        record = run_record(spec.inputs, spec.stores, run, spec.world)
        write_json(run / "ablate.json", record | ({"grown_from": grown} if grown else {}))
        stores = open_stores(spec.stores.get("bev"), spec.stores.get("pano"), spec.stores.get("objects"))
        summary = train_nav(
            spec.cfg,
            data,
            dataset,
            stores,
            run,
            resume=state == "partial",
            init=spec.init,
            store_paths=spec.stores,
            **quiet,
        )
        if not summary.get("finished"):
            raise InputError(f"{run}: training stopped by {summary.get('stopped_by')}, not finished")
        steps.trained += 1
    _learning_curve(run)
    ckpt = checkpoint_of(run)
    if not sub.exists():
        from bsg.nav.submission import write_submission

        if not ckpt.exists():
            raise _unscorable(run, split)

        stores = open_stores(spec.stores.get("bev"), spec.stores.get("pano"), spec.stores.get("objects"))
        threads = torch.get_num_threads()
        try:
            entries = navigate(
                str(ckpt),
                data,
                dataset,
                split,
                stores,
                16,
                resolve_device(spec.cfg.train.device, "train.device"),
                instructions=instructions,
            )
        finally:
            torch.set_num_threads(threads)
        write_submission(sub, entries)
        steps.navigated += 1
    from bsg.nav.evaluate import evaluate, load_submission, walk_agreement

    world, episodes, predictions = load_submission(data, dataset, split, sub)
    task = get_spec(dataset)
    summary, rows = evaluate(
        world,
        episodes,
        predictions,
        objects=task.object_goal,
        source=sub,
        split_name=world.paths.task(task.file_prefix, split).name,
    )
    record = {
        "summary": summary,
        "agreement": walk_agreement(episodes, predictions),
        "instructions": len(rows),
        "checkpoint": ckpt.name,
        "split": split,
        "instruction_mode": instructions,
        "dataset": dataset,
    }
    write_text_atomic(scores, json.dumps(record, indent=2, sort_keys=True) + "\n")
    steps.evaluated += 1
    return summary, steps


def _pool_run(args: tuple) -> tuple[str, dict, NavSteps]:
    spec, data, dataset, out, split, instructions = args
    torch.set_num_threads(1)
    summary, steps = complete_nav_run(spec, data, dataset, out, split, instructions=instructions)
    return spec.key, summary, steps


def run_pending(
    specs: list[NavRun],
    data: str,
    dataset: str,
    out: Path,
    split: str,
    jobs: int,
    progress: bool,
    echo: Callable[[str], None],
    instructions: str = "given",
) -> tuple[dict[str, dict], NavSteps]:
    """Complete every run of ``specs`` (distinct keys): in this process, or in ``jobs`` processes side by side."""
    results, steps = {}, NavSteps()
    name = scored_name(split, instructions)
    todo = [s for s in specs if not (out / "runs" / s.key / "eval" / f"{name}.json").exists()]
    for s in todo:  # before anything is scored: one unscorable record would stop the table half done
        run = out / "runs" / s.key
        scored = (run / "submission" / f"{name}.json").exists()
        if run_state(run) == "finished" and not scored and not checkpoint_of(run).exists():
            raise _unscorable(run, split)
    for s in specs:
        if s not in todo:
            results[s.key], _ = complete_nav_run(s, data, dataset, out, split, instructions=instructions)
    if jobs > 1 and len(todo) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        one = [replace(s, cfg=replace(s.cfg, train=replace(s.cfg.train, threads=1))) for s in todo]
        with ProcessPoolExecutor(min(jobs, len(one)), mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(_pool_run, (s, data, dataset, str(out), split, instructions)) for s in one]
            for n, fut in enumerate(as_completed(futures), 1):
                key, summary, st = fut.result()
                results[key] = summary
                steps.add(st)
                echo(f"  run {n}/{len(one)} done: runs/{key}")
        return results, steps
    for n, s in enumerate(todo, 1):
        echo(f"  run {n}/{len(todo)}: runs/{s.key} ({run_state(out / 'runs' / s.key)})")
        results[s.key], st = complete_nav_run(s, data, dataset, out, split, progress, instructions)
        steps.add(st)
    return results, steps


# -- the BEV stores of the detector rows -----------------------------------------------------------------------------
def untrained_folder(det_cfg, shards: str, out: Path) -> Path:
    """``out/det/untrained/<key>``: where :func:`untrained_bev_store` puts the store of ``det_cfg`` over ``shards``."""
    from bsg.experiments.det_table import run_key, shards_digest

    return out / "det" / "untrained" / run_key(det_cfg, shards_digest(shards))


def untrained_bev_store(det_cfg, shards: str, out: Path, progress: bool = False) -> tuple[Path, bool]:
    """The BEV store of ``det_cfg``'s detector at its random initialisation (``torch.manual_seed(train.seed)``) over
    every viewpoint of ``shards``, under ``out/det/untrained/<key>``; (store path, whether it was written now)."""
    from bsg.det.config import to_dict as det_dict
    from bsg.det.data import open_reader
    from bsg.det.model import build_model
    from bsg.writers.bev import extract

    folder = untrained_folder(det_cfg, shards, out)
    store = folder / "bev_store"
    if (store / "meta.json").exists():
        return store, False
    folder.mkdir(parents=True, exist_ok=True)
    write_json(
        folder / "untrained.json",
        {
            "config": det_dict(det_cfg),
            "shards": provenance_path(shards, folder),
            "seed": det_cfg.train.seed,
            "init": "random (torch.manual_seed(seed))",
        },
    )
    torch.manual_seed(det_cfg.train.seed)
    device = resolve_device(det_cfg.train.device, "detector train.device")
    model = build_model(det_cfg).to(device).eval()
    reader = open_reader(shards)
    extract(
        model,
        det_cfg,
        reader,
        reader.keys(),
        store,
        float16=False,
        batch_size=det_cfg.train.batch_size,
        workers=0,
        device=device,
        ckpt=f"untrained (random initialisation, seed {det_cfg.train.seed})",
        progress=progress,
    )
    return store, True


def store_checkpoint(store: Path) -> Path:
    """The detector checkpoint that extracted the BEV store ``store``: ``meta.json``'s ``checkpoint``, relative to
    the store folder (as ``bsg extract-bev`` and ``bsg det-table`` write it)."""
    meta = json.loads((store / "meta.json").read_text())
    ckpt = meta.get("checkpoint")
    path = store / ckpt if ckpt else None
    if path is not None and not path.is_file() and (store.parent / ckpt).is_file():
        path = store.parent / ckpt  # a bsg det-table store written before 2026-12-24 names it from the run folder
    if path is None or not path.is_file():
        raise InputError(
            f"{store / 'meta.json'}: checkpoint {ckpt!r} -> {path}: no such file (expected the detector checkpoint "
            "that extracted this store, to score it on --shards; leave --shards out to skip detection scores)"
        )
    return path


def score_store_detector(store: Path, digest: str, shards: str, split: str, out: Path, steps, progress: bool) -> dict:
    """The detection scores of the detector behind ``store`` on ``split`` of ``shards`` (``m3d2 eval``), in
    ``out/det/stores/<digest[:16]>/`` (predictions, eval); once evaluated, the checkpoint is not needed again."""
    from bsg.experiments.det_table import score_checkpoint

    folder = out / "det" / "stores" / digest[:16]
    summary = score_checkpoint(lambda: store_checkpoint(store), shards, split, folder, steps, progress)
    return {"det_run": _rel(folder, out), "det": {k: float(summary[k]) for k in DET_METRICS}}


def check_restored_runs(specs: dict[str, NavRun], pretrains: dict[str, tuple], out: Path) -> None:
    """Before any work: every store of the table opens (its meta against its arrays), and every run or pretraining
    that holds a checkpoint matches the stores it continues or is scored with (:func:`match_checkpoint`)."""
    opened: dict[tuple, object] = {}
    folders = [(out / "runs" / key, spec.stores, "nav") for key, spec in specs.items()]
    folders += [(folder, paths, "pretrain") for _, paths, folder, _ in pretrains.values()]
    for folder, paths, kind in folders:
        key = tuple(sorted(paths.items()))
        if key not in opened:
            opened[key] = open_stores(paths.get("bev"), paths.get("pano"), paths.get("objects"))
        last = folder / "last.pt"
        if last.is_file():
            match_checkpoint(opened[key], load_checkpoint(last, kind=kind), f"the run {_rel(folder, out)}", last)


def _mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1; 0 for a single value)."""
    a = np.asarray(values, dtype=np.float64)
    return float(a.mean()), (float(a.std(ddof=1)) if len(a) > 1 else 0.0)


def _rel(path: Path, out: Path) -> str:
    return path.relative_to(out).as_posix()


def _check_path(option: str, path, what: str) -> None:
    if path is None:
        raise InputError(f"{option}: required ({what})")
    if not Path(path).exists():
        raise InputError(f"{option} {path}: no such store (expected {what})")


def _estimate(out: Path, states: dict[str, str], base: NavConfig, jobs: int) -> str:
    done = [
        json.loads((out / "runs" / k / "run.json").read_text()).get("train_minutes")
        for k, s in states.items()
        if s == "finished"
    ]
    done = [m for m in done if m]
    pending = sum(s != "finished" for s in states.values())
    if not pending:
        return "nothing to train"
    if done:
        per, how = float(np.mean(done)), "the mean training time of the finished runs"
    elif base.train.max_minutes > 0:
        per, how = base.train.max_minutes, "train.max_minutes per run, an upper bound"
    else:
        return "no estimate (train.max_minutes is 0 and no run has finished)"
    return f"about {per * pending / max(1, jobs):.1f} min of training at {jobs} job{'s' if jobs > 1 else ''} ({how})"


def run_ablation(
    table: str,
    base: NavConfig,
    dataset: str,
    data: str,
    out: str | os.PathLike,
    *,
    pano: str | None = None,
    bev: str | None = None,
    objects: str | None = None,
    shards: str | None = None,
    depth_shards: str | None = None,
    det_shards: str | None = None,
    det_base=None,
    seeds: int = 3,
    det_seeds: int = 1,
    jobs: int = 1,
    only: tuple[str, ...] = (),
    seeds_for: dict[str, int] | None = None,
    pre_base=None,
    pre_seeds: int = 1,
    bev_stores: dict[str, str] | None = None,
    split: str = "val_unseen",
    instructions: str = "given",
    budget: str = "",
    dry_run: bool = False,
    adopt: bool = False,
    progress: bool = False,
    echo: Callable[[str], None] = print,
) -> tuple[dict, NavSteps]:
    """Complete every run of ``table`` (rows named in ``only``, or all) under ``out`` and return the table (the
    content of ``<table>.json``) with the step counts. ``det_base`` is the detector config of the untrained store
    (``components``) and of the detector variants (detector tables); navigator seed ``i`` reads the store of
    detector seed ``i mod det_seeds``; ``seeds_for[name]`` replaces ``seeds`` for that row (e.g. three seeds for the
    comparison the table is about, one for the others); a detector table's probes (variants the paper has no row
    of) run only when named in ``only``. ``bev_stores`` (name -> BEV store): the rows of
    ``bev-stores``, each store's detector scored on ``split`` of ``shards`` when ``shards`` is given.
    ``det_shards``: the build the detector variants train on, when it is not ``shards`` (``depth_shards`` is then its
    ``--with-depth`` build); see the module docstring. ``dry_run``:
    print the plan, write ``out/configs/<key>.yaml``, run nothing. ``adopt``: :func:`adopt_records` before anything
    runs."""
    rows, source = table_rows(table, bev_stores)
    seeds_for = dict(seeds_for or {})
    if dataset not in DATASETS:
        raise InputError(f"--dataset {dataset}: expected one of {', '.join(DATASETS)}")
    if seeds < 1 or det_seeds < 1 or pre_seeds < 1 or jobs < 1 or any(n < 1 for n in seeds_for.values()):
        raise InputError(
            f"--seeds {seeds} / --det-seeds {det_seeds} / --pretrain-seeds {pre_seeds} / --jobs {jobs} / --seeds-for "
            f"{' '.join(f'{k}={n}' for k, n in seeds_for.items()) or '-'}: expected >= 1"
        )
    for flag, names in (("--rows", set(only)), ("--seeds-for", set(seeds_for))):
        unknown = names - {r.name for r in rows}
        if unknown:
            raise InputError(
                f"{flag} {', '.join(sorted(unknown))}: not in table {table} "
                f"(choose from {', '.join(r.name for r in rows)})"
            )
    rows = tuple(r for r in rows if r.name in only) if only else tuple(r for r in rows if not r.probe)
    if not Path(data, "connectivity").is_dir():
        raise InputError(f"--data {data}: no connectivity folder (expected a world written by 'm3d2 synth')")
    _check_path("--pano", pano, "a panoramic store written by 'bsg extract-pano', or a DUET .hdf5 file")
    if any(r.bev == "given" and "policy.branch=pano" not in r.overrides for r in rows):
        _check_path("--bev", bev, "a BEV store written by 'bsg extract-bev'")
    if get_spec(dataset).object_goal:
        _check_path("--objects", objects, "an object store written by 'bsg extract-objects', for RGS on REVERIE")
    for r in rows:
        if r.bev == "store" and not Path(bev_stores[r.name], "meta.json").is_file():
            raise InputError(
                f"--bev-store {r.name}={bev_stores[r.name]}: no BEV store there (expected a folder written by "
                "'bsg extract-bev', with meta.json)"
            )
    for flag, build in (("--shards", shards), ("--det-shards", det_shards)):
        if build is not None and not Path(build).is_dir():
            raise InputError(f"{flag} {build}: no such build folder (expected a 'm3d2 build' output)")
    if det_shards is not None and not any(r.bev == "variant" for r in rows):
        raise InputError(
            f"--det-shards {det_shards}: table {table} trains no detector (only bev-models, z and targets do)"
        )
    det_rows = [r for r in rows if r.bev in ("untrained", "variant")]
    if det_rows:
        names = ", ".join(r.name for r in det_rows)
        if shards is None:
            raise InputError(f"--table {table}: row(s) {names} need --shards (a 'm3d2 build' folder)")
        if det_base is None:
            raise InputError(f"--table {table}: row(s) {names} need a detector config (--det-config)")
    pre_rows = [r.name for r in rows if r.init == "pretrain"]
    if pre_rows and pre_base is None:
        raise InputError(f"--table {table}: row(s) {', '.join(pre_rows)} need a pretraining config (--pretrain-config)")
    if depth_shards is None and any(r.det is not None and r.det.depth for r in rows):
        raise InputError(
            f"--table {table}: the bevdepth variant needs --depth-shards (a 'm3d2 build --with-depth' build)"
        )
    if not dry_run:  # a dry run writes the configs for another machine
        configs = {"train.device": base, "detector train.device": det_base, "pretraining train.device": pre_base}
        for what, cfg in configs.items():
            if cfg is not None:
                resolve_device(cfg.train.device, what)
    out = Path(out)
    steps = NavSteps()
    world = world_digest(data, dataset)
    identity: list[str] = []

    def world_id() -> str:  # what --adopt compares and each trained run records; parsed once, only when needed
        if not identity:
            identity.append(world_identity(data, dataset))
        return identity[0]

    digests: dict[str, str] = {}

    def digest(path: str) -> str:
        if path not in digests:
            digests[path] = store_digest(path)
        return digests[path]

    def digests_of(paths: dict[str, str]) -> dict[str, str]:  # a store not made yet keys by its path (dry run)
        return {k: (digest(p) if Path(p).exists() else p) for k, p in paths.items()}

    # the BEV store(s) of each row, per navigator seed (a dry run: where they are or will be, and the detectors' state)
    det_info: dict[str, list[dict]] = {}  # row name -> per detector seed: store, run, metrics
    if det_rows:
        from bsg.experiments.det_table import (
            Steps,
            complete_run,
            extract_over,
            over_folder,
            run_key,
            shards_digest,
            variant_configs,
        )

        if not dry_run:
            steps.det = Steps()
        for r in det_rows:
            if r.bev == "untrained":
                if dry_run:
                    store = untrained_folder(det_base, shards, out) / "bev_store"
                else:
                    store, new = untrained_bev_store(det_base, shards, out, progress)
                    steps.untrained += int(new)
                det_info[r.name] = [{"store": str(store), "det_run": _rel(store.parent, out)}]
                continue
            root = depth_shards if r.det.depth else (det_shards or shards)
            per = []
            for cfg in variant_configs(det_base, r.det, det_seeds):
                run = out / "det" / "runs" / run_key(cfg, shards_digest(root))
                if dry_run:
                    store = (over_folder(run, shards) if det_shards is not None else run) / "bev_store"
                    made = "made" if (store / "meta.json").exists() else "to extract"
                    echo(f"detector {r.name} seed {cfg.train.seed}: {_rel(run, out)} ({run_state(run)}; store {made})")
                    per.append({"store": str(store), "det_run": _rel(run, out), "det_seed": cfg.train.seed})
                    continue
                echo(f"detector {r.name} seed {cfg.train.seed}: {_rel(run, out)}")
                summary = complete_run(cfg, root, run, split, steps.det, progress, store=det_shards is None)
                entry = {
                    "store": str(run / "bev_store"),
                    "det_run": _rel(run, out),
                    "det_seed": cfg.train.seed,
                    "det": {k: float(summary[k]) for k in DET_METRICS},
                }
                if det_shards is not None:  # the navigator reads the detector over its own world
                    store, over = extract_over(run, shards, split, steps.det, progress)
                    entry |= {"store": str(store), "det_nav": {k: float(over[k]) for k in DET_METRICS}}
                per.append(entry)
            det_info[r.name] = per
    store_rows = [r for r in rows if r.bev == "store"]
    for r in store_rows:
        info = {"store": bev_stores[r.name]}
        if shards is not None and not dry_run:
            if steps.det is None:
                from bsg.experiments.det_table import Steps

                steps.det = Steps()
            echo(f"detector of {r.name}: scoring {bev_stores[r.name]} on {split} of {shards}")
            info |= score_store_detector(
                Path(bev_stores[r.name]), digest(bev_stores[r.name]), shards, split, out, steps.det, progress
            )
        det_info[r.name] = [info]

    plan: list[tuple[Row, list[NavRun], list[dict]]] = []
    specs: dict[str, NavRun] = {}
    pretrains: dict[str, tuple] = {}  # key -> (config, stores, folder, inputs): the pretraining runs, trained first
    for r in rows:
        runs, infos = [], []
        for i, cfg in enumerate(row_configs(base, r, seeds_for.get(r.name, seeds))):
            info = {}
            if r.bev == "given":
                row_bev = bev
            elif r.bev == "store":
                info = det_info[r.name][0]
                row_bev = info["store"]
            else:
                info = det_info[r.name][i % len(det_info[r.name])]
                row_bev = info["store"]
            paths = needed_stores(cfg, dataset, row_bev, pano, objects)
            store_digests = digests_of(paths)
            init_key = init = None
            if r.init == "pretrain":
                pre_cfg = pretrain_config(pre_base, cfg, i, pre_seeds)
                pre_paths = pretrain_stores(dataset, row_bev, pano, objects)
                pre_digests = digests_of(pre_paths)
                init_key = nav_key(pre_cfg, dataset, world, pre_digests)
                folder = out / "pretrain" / init_key
                pre_inputs = key_inputs(pre_cfg, dataset, world, pre_digests)
                pretrains.setdefault(init_key, (pre_cfg, pre_paths, folder, pre_inputs))
                init = str(folder)  # its checkpoint once it is trained (below)
                info = {**info, "pretrain_run": _rel(folder, out), "pretrain_seed": pre_cfg.train.seed}
            key = nav_key(cfg, dataset, world, store_digests, init_key)
            inputs = key_inputs(cfg, dataset, world, store_digests, init_key)
            spec = specs.setdefault(key, NavRun(key, cfg, paths, inputs, init))
            runs.append(spec)
            infos.append(info)
        plan.append((r, runs, infos))

    if adopt:
        adopted = adopt_records(specs, pretrains, out, world_id(), move=not dry_run, echo=echo)
        echo(
            f"--adopt: {len(adopted)} record{'s' if len(adopted) != 1 else ''} "
            + ("would be adopted" if dry_run else "adopted")
        )
    states = {k: run_state(out / "runs" / k) for k in specs}
    counts = {s: sum(v == s for v in states.values()) for s in ("finished", "partial", "missing")}
    grows = sum(shorter_run(specs[k].inputs, out / "runs") is not None for k, v in states.items() if v == "missing")
    total = sum(len(runs) for _, runs, _ in plan)
    per_row = sorted({len(runs) for _, runs, _ in plan})
    seeds_text = "/".join(map(str, per_row)) + (" seeds" if per_row != [1] else " seed")
    echo(
        f"{table}: {len(rows)} rows x {seeds_text} = {total} navigator runs, "
        f"{len(specs)} distinct: {counts['finished']} finished, {counts['partial']} to resume, "
        f"{counts['missing']} to train"
        + (f" ({grows} of them grown from a shorter finished run)" if grows else "")
        + f"; {_estimate(out, states, base, jobs)}"
    )
    if pretrains:
        todo = [pre for pre in pretrains.values() if run_state(pre[2]) != "finished"]
        minutes = sum(pre[0].train.max_minutes for pre in todo)
        echo(
            f"pretraining first, in this process: {len(pretrains)} run{'s' if len(pretrains) > 1 else ''}, "
            f"{len(todo)} to train" + (f" (at most {minutes:.1f} min: train.max_minutes)" if todo and minutes else "")
        )
    if dry_run:
        for key, spec in specs.items():
            write_text_atomic(out / "configs" / f"{key}.yaml", to_yaml(spec.cfg))
        for key, (pre_cfg, *_) in pretrains.items():
            write_text_atomic(out / "configs" / f"pretrain-{key}.yaml", to_yaml(pre_cfg))
        echo(
            f"dry run: wrote {len(specs)} configs to {out / 'configs'}"
            + (f" and {len(pretrains)} pretraining configs (pretrain-<key>.yaml)" if pretrains else "")
            + (" (the keys of a detector row are final once its store exists)" if det_rows else "")
        )
        return {"table": table, "dry_run": True, "runs": {k: s.stores for k, s in specs.items()}}, steps

    check_restored_runs(specs, pretrains, out)
    for n, (pre_cfg, pre_paths, folder, pre_inputs) in enumerate(pretrains.values(), 1):
        echo(f"pretraining {n}/{len(pretrains)} (seed {pre_cfg.train.seed}): {_rel(folder, out)} ({run_state(folder)})")
        world_now = world_id() if run_state(folder) != "finished" else ""  # the identity, only when it trains
        steps.pretrained += complete_pretrain_run(
            pre_cfg, data, dataset, pre_paths, folder, pre_inputs, world_now, progress
        )
    specs = {k: replace(s, init=str(checkpoint_of(Path(s.init)))) if s.init else s for k, s in specs.items()}
    specs = {
        k: s if run_state(out / "runs" / k) == "finished" else replace(s, world=world_id()) for k, s in specs.items()
    }
    results, nav_steps = run_pending(
        list(specs.values()), data, dataset, out, split, jobs, progress, echo, instructions
    )
    steps.add(nav_steps)
    metrics = NAV_METRICS[dataset]
    out_rows = []
    for n, (r, runs, infos) in enumerate(plan, 1):
        per_seed = []
        for spec, info in zip(runs, infos):
            folder = out / "runs" / spec.key
            summary = results[spec.key]
            entry = {
                "seed": spec.cfg.train.seed,
                "run": _rel(folder, out),
                "config": _rel(folder / "config.yaml", out),
                "checkpoint": _rel(checkpoint_of(folder), out),
                "eval": _rel(folder / "eval" / f"{scored_name(split, instructions)}.json", out),
                "metrics": {k: float(summary[k]) for k in metrics},
                "summary": {k: float(v) for k, v in summary.items()},  # every eval-nav metric (TL, NE, OSR, ...)
            }
            entry |= {
                k: v
                for k, v in info.items()
                if k in ("det_run", "det_seed", "det", "det_nav", "pretrain_run", "pretrain_seed")
            }
            if r.bev == "store":  # given, outside the table folder
                entry["bev_store"] = provenance_path(info["store"], out)
            elif r.bev != "given":
                entry["bev_store"] = _rel(Path(info["store"]), out)
            run_json = folder / "run.json"
            if run_json.exists():  # the steps a time budget gave (they differ between CPUs) and the selected one
                meta = json.loads(run_json.read_text())
                entry |= {"steps": meta.get("steps"), "best_step": (meta.get("best") or {}).get("step")}
            record = folder / "ablate.json"
            if record.exists() and "adopted" in (recorded := json.loads(record.read_text())):
                entry["adopted_from"] = recorded["adopted"]["from"]
            per_seed.append(entry)
        stats = {k: _mean_std([e["metrics"][k] for e in per_seed]) for k in metrics}
        row = {
            "name": r.name,
            "overrides": list(r.overrides),
            "bev": r.bev,
            "init": r.init,
            "seeds": [e["seed"] for e in per_seed],
            "runs": [e["run"] for e in per_seed],
            "configs": [e["config"] for e in per_seed],
            "checkpoints": [e["checkpoint"] for e in per_seed],
            "mean": {k: m for k, (m, _) in stats.items()},
            "std": {k: s for k, (_, s) in stats.items()},
            "per_seed": per_seed,
            "paper": {**r.paper.get(dataset, {}), **({"det": r.paper["det"]} if "det" in r.paper else {})},
            "note": "; ".join(filter(None, [r.note, r.paper.get("note", "")])),
        }
        if r.det is not None or (r.bev == "store" and "det" in det_info[r.name][0]):
            distinct = {e["det_run"]: e["det"] for e in per_seed}  # detector runs shared by navigator seeds count once
            det_stats = {k: _mean_std([d[k] for d in distinct.values()]) for k in DET_METRICS}
            row |= {
                "det_overrides": list(r.det.overrides) if r.det is not None else [],
                "det_runs": list(distinct),
                "det_mean": {k: m for k, (m, _) in det_stats.items()},
                "det_std": {k: s for k, (_, s) in det_stats.items()},
            }
            if all("det_nav" in e for e in per_seed):  # the same detectors on the navigation world (--det-shards)
                nav_det = {e["det_run"]: e["det_nav"] for e in per_seed}
                nav_stats = {k: _mean_std([d[k] for d in nav_det.values()]) for k in DET_METRICS}
                row |= {
                    "det_nav_mean": {k: m for k, (m, _) in nav_stats.items()},
                    "det_nav_std": {k: s for k, (_, s) in nav_stats.items()},
                }
        out_rows.append(row)
        m = row["mean"]
        echo(
            f"[{n}/{len(plan)}] {table} {r.name}: "
            + "  ".join(f"{LABELS[k]} {100 * m[k]:.2f}" for k in metrics)
            + f"  ({len(runs)} seed{'s' if len(runs) > 1 else ''})"
        )
    result = {
        "table": table,
        "source": source,
        "dataset": dataset,
        "split": split,
        "instruction_mode": instructions,
        "budget": budget,
        "units": "rates as fractions in [0, 1] (the markdown and the PNG show percent)",
        "metrics": list(metrics),
        "det_metrics": list(DET_METRICS) if table in DET_TABLES or (store_rows and shards is not None) else [],
        "base_config": to_dict(base),
        "det_base_config": None if not det_rows else _det_dict(det_base),
        "pretrain_base_config": to_dict(pre_base) if pre_rows else None,
        "world": {"path": provenance_path(data, out), "digest": world},
        "stores": {
            k: {"path": provenance_path(p, out), "digest": digest(str(p))}
            for k, p in (("bev", bev), ("pano", pano), ("objects", objects))
            if p
        },
        "bev_stores": {
            r.name: {"path": provenance_path(bev_stores[r.name], out), "digest": digest(bev_stores[r.name])}
            for r in store_rows
        },
        "shards": None if shards is None else provenance_path(shards, out),
        "depth_shards": None if depth_shards is None else provenance_path(depth_shards, out),
        "det_shards": None if det_shards is None else provenance_path(det_shards, out),
        "paper_note": "the paper's rows are real Matterport3D / R2R / REVERIE val unseen after pretraining; ours are "
        "the procedural world's split at this budget",
        "rows": out_rows,
    }
    return result, steps


def _det_dict(cfg) -> dict:
    from bsg.det.config import to_dict as det_dict

    return det_dict(cfg)


# -- the table files -------------------------------------------------------------------------------------------------
def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.2f}"


def _per_seed(row: dict) -> str:
    """Each seed's SR (percent) and trajectory length (metres): a seed that has not yet learnt to stop walks to the
    action budget (long TL), which a mean ± std hides."""
    parts = []
    for e in row.get("per_seed", []):
        s = e.get("summary", {})
        parts.append(f"{100 * e['metrics']['sr']:.1f} / {s['tl']:.1f}" if "tl" in s else "—")
    return ", ".join(parts) or "—"


def _steps(row: dict) -> str:
    """Each seed's optimiser steps and the step of its selected checkpoint: under a time budget (``max_minutes``)
    they depend on the CPU, so runs of two machines compare at these steps, not at their minutes."""
    parts = [f"{e['steps']} ({e.get('best_step') or '-'})" for e in row.get("per_seed", []) if e.get("steps")]
    return ", ".join(parts) or "—"


def markdown(result: dict) -> str:
    """The table as GitHub markdown: our mean ± std per metric (percent), the paper's row, the run folders."""
    metrics, det = result["metrics"], result.get("det_metrics") or []
    paper_keys = [k for k in metrics if any(k in r["paper"] for r in result["rows"])]
    paper_det = [k for k in det if k.endswith("0.50") and any(k in r["paper"].get("det", {}) for r in result["rows"])]
    nav_det = any("det_nav_mean" in r for r in result["rows"])  # --det-shards: the detectors on the navigation world
    head = [
        "row",
        "overrides",
        "seeds",
        *(LABELS[k] for k in metrics),
        *det,
        *(["detector on the navigation world: " + " / ".join(NAV_DET_METRICS)] if nav_det else []),
        *(f"paper {LABELS[k]}" for k in paper_keys),
        *(f"paper {k}" for k in paper_det),
        "seeds' SR / TL (m)",
        "seeds' steps (best)",
        "runs",
    ]
    lines = [
        f"# {result['table']}: {result['dataset']} {result['split']}{_shuffled_note(result)} ({result['source']})",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    notes = []
    for r in result["rows"]:
        one = len(r["seeds"]) == 1  # one seed has no spread: the value alone, not "± 0.00"

        def cell(mean, std, one=one):
            return f"{100 * mean:.2f}" if one else f"{100 * mean:.2f} ± {100 * std:.2f}"

        ours = [cell(r["mean"][k], r["std"][k]) for k in metrics]
        one_det = len(r.get("det_runs", [])) == 1  # one detector read by every seed: its value, no spread
        dets = [cell(r["det_mean"][k], r["det_std"][k], one_det) for k in det] if "det_mean" in r else ["—"] * len(det)
        if nav_det:
            dets.append(
                " / ".join(cell(r["det_nav_mean"][k], r["det_nav_std"][k], one_det) for k in NAV_DET_METRICS)
                if "det_nav_mean" in r
                else "—"
            )
        paper = [_pct(r["paper"].get(k)) for k in paper_keys]
        paper += [_pct(r["paper"].get("det", {}).get(k)) for k in paper_det]
        overrides = [*r["overrides"], *r.get("det_overrides", [])]
        cells = [
            r["name"].replace("|", "\\|"),
            " ".join(f"`{o}`" for o in overrides) or "(base)",
            str(len(r["seeds"])),
            *ours,
            *dets,
            *paper,
            _per_seed(r),
            _steps(r),
            ", ".join(dict.fromkeys(r["runs"])),
        ]
        lines.append("| " + " | ".join(cells) + " |")
        if r.get("note"):
            notes.append(f"- {r['name']}: {r['note']}.")
    adopted = [e["run"] for r in result["rows"] for e in r["per_seed"] if "adopted_from" in e]
    if adopted:
        notes.append(
            f"- adopted (`--adopt`): {', '.join(dict.fromkeys(adopted))}, records trained on a world and "
            "stores of the same identities with other bytes (another CPU); their ablate.json names the original key."
        )
    if nav_det:
        notes.insert(
            0,
            f"- Detectors trained on `{result['det_shards']}`: the detection columns score them on its "
            f"{result['split']}, the navigation-world column on the {result['split']} of `{result['shards']}`, "
            "over which their BEV stores (what the navigator reads) were extracted.",
        )
    lines += [
        "",
        f"Percent; mean ± sample std over seeds (one seed: its value). Paper: {result['source']}; "
        f"{result['paper_note']}.",
        *notes,
    ]
    return "\n".join(lines) + "\n"


def plot(result: dict, path: str | os.PathLike) -> None:
    """Bar charts, one per metric: our mean with std error bars and each seed as a dot, the paper's value (hatched)
    beside each row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    panels = [
        (
            k,
            LABELS[k],
            [r["mean"][k] for r in rows],
            [r["std"][k] for r in rows],
            [r["paper"].get(k, np.nan) for r in rows],
            [[e["metrics"][k] for e in r.get("per_seed", [])] for r in rows],
        )
        for k in result["metrics"]
    ]
    shown = ("mAP@0.25", "mAP@0.50") if result["table"] == BEV_STORES else ("mAP@0.50", "mAR@0.50")  # paper: IoU 0.5
    for k in result.get("det_metrics") or []:
        if k in shown and all("det_mean" in r for r in rows):
            panels.append(
                (
                    k,
                    k,
                    [r["det_mean"][k] for r in rows],
                    [r["det_std"][k] for r in rows],
                    [r["paper"].get("det", {}).get(k, np.nan) for r in rows],
                    [[d[k] for d in {e["det_run"]: e["det"] for e in r["per_seed"]}.values()] for r in rows],
                )
            )
    x = np.arange(len(rows))
    fig, axes = plt.subplots(1, len(panels), figsize=(1.2 + (0.9 * len(rows) + 0.6) * len(panels), 3.8), squeeze=False)
    w = 0.38
    for ax, (_, label, ours, err, paper, seeds) in zip(axes[0], panels):
        ax.bar(
            x - w / 2, 100 * np.asarray(ours), w, yerr=100 * np.asarray(err), capsize=3, color="tab:blue", label="ours"
        )
        for i, vals in enumerate(seeds):  # each seed (or distinct detector run) as a dot on its bar
            ax.plot(np.full(len(vals), x[i] - w / 4), 100 * np.asarray(vals), "o", ms=3, color="black", zorder=3,
                    label="seeds" if i == 0 and ax is axes[0][0] else None)  # fmt: skip
        ax.bar(
            x + w / 2,
            100 * np.asarray(paper, dtype=float),
            w,
            color="white",
            edgecolor="tab:gray",
            hatch="//",
            label="paper",
        )
        ax.set_xticks(x, [r["name"] for r in rows], rotation=30, ha="right", fontsize=7)
        ax.set_ylim(0, 100)
        ax.set_title(f"{label} (%)", fontsize=9)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{result['table']}: {result['dataset']} {result['split']}{_shuffled_note(result)}", fontsize=10)
    fig.tight_layout()
    with open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=100)
    plt.close(fig)


def _shuffled_note(result: dict) -> str:
    return ", instructions shuffled (vision-only probe)" if result.get("instruction_mode", "given") != "given" else ""


def write_table(result: dict, out: str | os.PathLike) -> list[Path]:
    """Write ``<table>.json``, ``<table>.md`` and ``<table>.png`` into ``out``; returns the paths."""
    return write_table_files(result, out, markdown, plot)


RECORD_DIRS = ("eval",)  # the run folder's sub-folders a record keeps (not tb/, submission/ or a BEV store)


def export_records(result: dict, paths: list[Path], out: str | os.PathLike, dest: str | os.PathLike) -> list[str]:
    """Copy a written table (``paths``) and the record of every run it names into ``dest``, in the table folder's
    layout: each navigator and pretraining run's top-level files but its checkpoints (``*.pt``), and its ``eval/``.
    Small enough to commit, and copied back into a table folder the runs count as finished (their keys are
    content-addressed), so the same ``ablate`` command on another machine trains only what is missing. Detector runs
    are left out: the BEV store a navigator row reads is made from the detector's checkpoint, so a fresh machine
    trains them again either way; a given store's detection scores (``bev-stores``) are copied, so the table is
    rebuilt without its checkpoint. Returns the run folders copied, relative to ``dest``."""
    out, dest = Path(out), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for p in paths:
        shutil.copy2(p, dest / p.name)
    folders = set()
    for row in result["rows"]:
        for e in row["per_seed"]:
            folders.update(e[k] for k in ("run", "pretrain_run") if e.get(k))
            if row["bev"] == "store" and e.get("det_run"):  # a given store's detection scores (its eval/)
                folders.add(e["det_run"])
    for rel in sorted(folders):
        src, dst = out / rel, dest / rel
        dst.mkdir(parents=True, exist_ok=True)
        for f in src.iterdir():
            if f.is_file() and f.suffix != ".pt":
                shutil.copy2(f, dst / f.name)
            elif f.is_dir() and f.name in RECORD_DIRS:
                shutil.copytree(f, dst / f.name, dirs_exist_ok=True)
    return sorted(folders)


__all__ = [
    "TABLES",
    "NAV_TABLES",
    "DET_TABLES",
    "NAV_METRICS",
    "DET_METRICS",
    "BUDGETS",
    "Row",
    "NavRun",
    "NavSteps",
    "table_rows",
    "file_fingerprint",
    "PROVENANCE_FIELDS",
    "store_digest",
    "store_identity",
    "adopt_records",
    "world_digest",
    "world_identity",
    "nav_key",
    "row_configs",
    "needed_stores",
    "run_state",
    "complete_nav_run",
    "untrained_bev_store",
    "BEV_STORES",
    "store_checkpoint",
    "score_store_detector",
    "run_ablation",
    "markdown",
    "plot",
    "write_table",
    "export_records",
]
