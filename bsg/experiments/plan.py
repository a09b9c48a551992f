"""The paper's navigation ablations (Tables 4-10 of ``paper/bsg-iccv2023.tex``) as rows, and the run configs of a row.

A table is a list of :class:`Row` (a name, navigator ``--set`` overrides, which BEV store it reads, the paper's
row); :func:`table_rows` gives them, :func:`select_rows` the ones a command asks for, :func:`row_configs` each seed's
resolved config, :func:`needed_stores` the stores a config reads and :func:`pretrain_config` the pretraining run a
finetuned seed starts from. Pure: no file is read or written here.

``w/o detection`` (Table 4, row 3): the paper's BEV encoder trained by navigation only is not possible here, because
the navigator reads stores and never runs (or imports) the detector. The row reads the store of an *untrained*
detector instead (:func:`bsg.experiments.runs.untrained_bev_store`): the same architecture and grid, no detection
training. It measures what the detection objective adds to a fixed encoder, not what a jointly trained encoder
would reach.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from bsg.experiments.det_table import TABLES as DET_VARIANTS
from bsg.experiments.table import check_selection
from bsg.nav.data import get_spec
from bsg.navigator.config import NavConfig, apply_overrides
from m3d2.errors import InputError

DATASETS = ("r2r", "reverie")
NAV_METRICS = {"r2r": ("sr", "spl"), "reverie": ("sr", "spl", "rgs", "rgspl")}
DET_METRICS = ("mAP@0.25", "mAR@0.25", "mAP@0.50", "mAR@0.50")
NAV_DET_METRICS = ("mAP@0.25", "mAR@0.25", "mAP@0.50")  # the markdown's one column of the detectors on the nav world
LABELS = {"sr": "SR", "spl": "SPL", "rgs": "RGS", "rgspl": "RGSPL"}
CURVE_METRICS = ("sr", "spl")  # a seed's learning curve in <table>.json: [step, val sr, val spl] per validation
BUDGETS = {"small": ("nav_demo", "det_demo", "pretrain_demo"), "paper": ("nav_paper", "det_paper", "pretrain_paper")}
DET_TABLES = {"bev-models": "view-transformers", "z": "z", "targets": "targets"}  # ours -> bsg.experiments.det_table's


@dataclass(frozen=True)
class TableInputs:
    """What a table reads: the world (``data``, ``dataset``), the stores (paths), the builds the detector rows
    train on and extract over, and the given BEV stores of ``bev-stores`` (row name -> path)."""

    data: str
    dataset: str
    pano: str | None = None
    bev: str | None = None
    objects: str | None = None
    shards: str | None = None
    depth_shards: str | None = None
    det_shards: str | None = None
    bev_stores: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Row:
    """One row: navigator ``overrides`` on the base config; ``bev`` which BEV store it reads (``given``: ``--bev``;
    ``untrained``: an untrained detector's, see the module docstring; ``variant``: the detector variant ``det``'s);
    ``paper`` the paper's numbers per dataset (fractions), with ``det`` (mAP / mAR @0.50) for detector rows."""

    name: str
    overrides: tuple[str, ...] = ()
    paper: dict = field(default_factory=dict)
    bev: str = "given"
    det: object = None  # a bsg.experiments.det_table.Variant for the detector tables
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

# The detector tables: navigation numbers per detector variant (bsg.experiments.det_table.TABLES), the detection row
# from there.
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
    rows = []
    for v in DET_VARIANTS[DET_TABLES[table]]:
        paper = dict(_DET_NAV[table].get(v.name, {}))  # {}: a variant the paper has no row of
        if v.paper:
            paper["det"] = {k: x for k, x in v.paper.items() if k in DET_METRICS}
            if v.paper.get("note"):
                paper["note"] = "; ".join(filter(None, [paper.get("note"), v.paper["note"]]))
        rows.append(Row(v.name, (), paper, bev="variant", det=v))
    return tuple(rows), _DET_SOURCE[table]


def select_rows(
    table: str,
    dataset: str,
    only: tuple[str, ...],
    counts: dict[str, int],
    seeds_for: dict[str, int],
    bev_stores: dict[str, str] | None = None,
) -> tuple[tuple[Row, ...], str]:
    """The rows of ``table`` a command runs (those named in ``only``, else all but a detector table's probes) and
    the paper table they come from; ``counts`` the run counts to check (flag -> count, each >= 1), with the
    per-row ones of ``seeds_for``. An unknown dataset, a count below 1 or a row name not in the table is an error."""
    rows, source = table_rows(table, bev_stores)
    if dataset not in DATASETS:
        raise InputError(f"--dataset {dataset}: expected one of {', '.join(DATASETS)}")
    check_selection(table, [r.name for r in rows], only, "--rows", counts, seeds_for)
    rows = tuple(r for r in rows if r.name in only) if only else tuple(r for r in rows if not r.probe)
    return rows, source


def pretrain_config(pre_base, cfg: NavConfig, index: int, pre_seeds: int):
    """The pretraining config of navigator seed ``index``: ``pre_base`` with the navigator's model and policy (so
    that ``--init`` loads strictly) and ``train.seed`` = base seed + ``index mod pre_seeds``."""
    return replace(
        pre_base,
        model=cfg.model,
        policy=cfg.policy,
        train=replace(pre_base.train, seed=pre_base.train.seed + index % pre_seeds),
    )


def pretrain_stores(dataset: str, bev, pano, objects) -> dict[str, str]:
    """The stores pretraining reads: BEV and panoramic, and the object store whenever given (MRC's labels on every
    dataset, the object tokens on REVERIE)."""
    return {k: str(v) for k, v in (("bev", bev), ("pano", pano), ("objects", objects)) if v}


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
