"""``m3d2 stats --tasks WORLD``: the navigation-benchmark statistics of a world's R2R and REVERIE files.

Every number is a property of the task files and the navigation graph (:func:`m3d2.io.connectivity.nav_graph`:
included viewpoints, ``unobstructed`` edges weighted by the Euclidean distance of the pose translations, metres).
Per dataset and split:

- ``viewpoints_per_scan``: included viewpoints of the scans the split's paths use (mean, min, max);
- ``distance_m``: shortest start-goal distance over the graph, mean over the paths that give a goal;
- ``path_edges``: ``len(path) - 1``, mean over the same paths;
- ``within_margin``: per path, the share of its scan's included viewpoints whose shortest-path distance to the
  goal is below the 3 m success margin (``NE < 3`` as the R2R evaluator), averaged over paths: the success rate
  of an agent that stops at a uniformly drawn viewpoint;
- ``vocabulary``: distinct words of the instructions (:func:`words`);
- ``opening_share``: share of the instructions whose first 4 words are one of the 10 most common 4-word openings
  of the split (an instruction of fewer than 4 words has no opening and counts as not matching);
- ``duplicate_instructions``: instructions with the same words as an earlier instruction of the same path.

The goal of a path is its last viewpoint (for REVERIE too: the official paths end where the target is seen).
A path of one viewpoint gives no goal (the official test files have only the start): the goal statistics of a
split are over the paths that give one, and are None where none does.

Loading (:func:`read_world_tasks`), graph measurement one scan at a time (:func:`measure_paths`), the pure
statistics (:func:`split_stats`) and the table (:func:`format_tables`) are separate steps.
"""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import networkx as nx

from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic
from m3d2.io.connectivity import nav_graph, read_connectivity
from m3d2.io.house import read_house
from m3d2.io.layout import WorldPaths
from m3d2.io.tasks import R2RItem, read_r2r, read_reverie

DATASETS = ("R2R", "REVERIE")
SPLITS = ("train", "val_seen", "val_unseen", "test")
REQUIRED_SPLITS = ("train", "val_seen", "val_unseen")  # test is optional (not every release ships it)
SUCCESS_MARGIN_M = 3.0
OPENING_WORDS, TOP_OPENINGS = 4, 10

# The real benchmark, for comparison. Computed from the public R2R and connectivity files: 10,567 included
# viewpoints over the 90 Matterport3D scans; start-goal distance, path edges (paths of 5-7 viewpoints), the share of
# viewpoints within 3 m of the goal, the vocabulary and the top-10 4-word openings over R2R. Split sizes: R2R paper
# (Anderson et al. 2018: 7,189 paths, 21,567 instructions) and REVERIE paper (Qi et al. 2020: 21,702 instructions);
# scans per split: the Matterport3D benchmark scan splits. None: no real number at hand.
_MATTERPORT_VIEWPOINTS = {"mean": 10567 / 90, "total": 10567, "scans": 90}
REAL_STATS = {
    "R2R": {
        "viewpoints_per_scan": _MATTERPORT_VIEWPOINTS,
        "distance_m": 9.5,
        "path_edges": 5.0,
        "within_margin": 0.07,
        "vocabulary": 2540,
        "opening_share": 0.17,
        "splits": {
            "train": {"scans": 61, "paths": 4675, "instructions": 14025},
            "val_seen": {"scans": None, "paths": 340, "instructions": 1020},
            "val_unseen": {"scans": 11, "paths": 783, "instructions": 2349},
            "test": {"scans": 18, "paths": 1391, "instructions": 4173},
        },
    },
    "REVERIE": {
        "viewpoints_per_scan": _MATTERPORT_VIEWPOINTS,
        "splits": {
            "train": {"instructions": 10466},
            "val_seen": {"instructions": 1423},
            "val_unseen": {"instructions": 3521},
            "test": {"instructions": 6292},
        },
    },
}

# Lower-cased letters, with inner apostrophes kept ("don't", "room's"): a quote mark alone is not a word.
_WORD = re.compile(r"[a-z]+(?:'[a-z]+)*")


def words(text: str) -> list[str]:
    """The lower-cased words of an instruction (letters and inner apostrophes; digits and punctuation split)."""
    return _WORD.findall(text.lower())


def vocabulary(instructions: Iterable[str]) -> int:
    """Number of distinct words (:func:`words`) over ``instructions``."""
    return len({w for text in instructions for w in words(text)})


def opening_share(instructions: Sequence[str], n_words: int = OPENING_WORDS, top: int = TOP_OPENINGS) -> float | None:
    """Share of ``instructions`` whose first ``n_words`` words are one of the ``top`` most common such openings
    (instructions of fewer words count in the denominator only); None for no instructions. Ties at the last place
    do not change the share: every tied opening has the same count."""
    if not instructions:
        return None
    openings = Counter(tuple(w[:n_words]) for w in map(words, instructions) if len(w) >= n_words)
    return sum(n for _, n in openings.most_common(top)) / len(instructions)


def duplicate_instructions(items: Iterable[R2RItem]) -> int:
    """Instructions whose words (:func:`words`) equal those of an earlier instruction of the same path."""
    return sum(len(it.instructions) - len({tuple(words(t)) for t in it.instructions}) for it in items)


@dataclass(frozen=True)
class ScanInfo:
    """One scan: its included viewpoints and, where its ``.house`` was read, the levels they stand on."""

    included: int
    levels: int | None = None


@dataclass(frozen=True)
class PathGoal:
    """The goal measures of one path: shortest start-goal distance (m), edges, and the share of its scan's
    included viewpoints with a shortest-path distance to the goal below the margin."""

    distance_m: float
    edges: int
    within_margin: float


@dataclass(frozen=True)
class TaskFile:
    """The items of one task file (``dataset`` R2R or REVERIE)."""

    dataset: str
    split: str
    path: Path
    items: list[R2RItem]


def read_world_tasks(world: str | os.PathLike) -> list[TaskFile]:
    """The R2R and REVERIE files of a world folder. R2R needs train, val_seen and val_unseen (test optional);
    REVERIE is optional, but once one of its files is there it needs the same three. InputError otherwise."""
    paths = WorldPaths(world)
    if not paths.root.is_dir():
        raise InputError(f"{paths.root}: no such world folder (expected what 'm3d2 synth --out' writes)")
    out = []
    for dataset in DATASETS:
        present = [s for s in SPLITS if paths.task(dataset, s).is_file()]
        if dataset == "REVERIE" and not present:
            continue
        for split in REQUIRED_SPLITS:
            if split not in present:
                raise InputError(f"{paths.task(dataset, split)}: missing task file (expected the {dataset} "
                                 f"{split} split, {dataset}_{split}.json, in {paths.tasks_dir})")
        reader = read_r2r if dataset == "R2R" else read_reverie
        out += [TaskFile(dataset, s, paths.task(dataset, s), reader(paths.task(dataset, s))) for s in present]
    return out


def goal_measures(graph: nx.Graph, path: Sequence[str], margin: float = SUCCESS_MARGIN_M,
                  from_goal: dict[str, float] | None = None) -> PathGoal:
    """:class:`PathGoal` of ``path`` (start ``path[0]``, goal ``path[-1]``, both nodes of ``graph``, connected).
    ``from_goal``: the shortest distances from the goal, if already known."""
    if from_goal is None:
        from_goal = nx.single_source_dijkstra_path_length(graph, path[-1], weight="weight")
    within = sum(1 for d in from_goal.values() if d < margin)
    return PathGoal(float(from_goal[path[0]]), len(path) - 1, within / graph.number_of_nodes())


def _levels(world: WorldPaths, scan: str, included: set[str]) -> int:
    """Distinct levels of the regions of the included panoramas of a scan's ``.house``."""
    house_path = world.scan(scan).house
    if not house_path.is_file():
        raise InputError(f"{house_path}: missing .house file (expected for the levels of scan {scan})")
    house = read_house(house_path)
    levels = {house.regions[p.region].level for p in house.panoramas if p.name in included and p.region >= 0}
    return len(levels)


def measure_paths(world: str | os.PathLike, files: list[TaskFile], margin: float = SUCCESS_MARGIN_M,
                  levels: bool = False) -> tuple[dict[str, ScanInfo], dict[tuple[str, str], list[PathGoal | None]]]:
    """Read the graph of one scan at a time and measure every path on it.

    Returns ``{scan: ScanInfo}`` and ``{(dataset, split): [PathGoal or None (no goal)]}`` in the items' order.
    InputError for a scan without a connectivity file, a path viewpoint that is not an included viewpoint of it,
    or a goal the start cannot reach.
    """
    paths = WorldPaths(world)
    by_scan: dict[str, list[tuple[TaskFile, int]]] = {}
    for f in files:
        for i, item in enumerate(f.items):
            by_scan.setdefault(item.scan, []).append((f, i))
    goals: dict[tuple[str, str], list[PathGoal | None]] = {(f.dataset, f.split): [None] * len(f.items) for f in files}
    scans: dict[str, ScanInfo] = {}
    for scan in sorted(by_scan):
        conn = paths.connectivity(scan)
        if not conn.is_file():
            f = by_scan[scan][0][0]
            raise InputError(f"{conn}: missing connectivity file (expected for scan {scan}, used by {f.path})")
        graph = nav_graph(read_connectivity(conn))
        from_goal: dict[str, dict[str, float]] = {}  # goal -> shortest distances from it, per scan
        for f, i in by_scan[scan]:
            item = f.items[i]
            for vp in item.path:
                if vp not in graph:
                    raise InputError(f"{f.path}: {item.label}: viewpoint {vp} is not an included viewpoint of {conn}")
            if len(item.path) < 2:
                continue
            goal = item.path[-1]
            if goal not in from_goal:
                from_goal[goal] = nx.single_source_dijkstra_path_length(graph, goal, weight="weight")
            if item.path[0] not in from_goal[goal]:
                raise InputError(f"{f.path}: {item.label}: goal {goal} cannot be reached from the start "
                                 f"{item.path[0]} over the graph of {conn}")
            goals[(f.dataset, f.split)][i] = goal_measures(graph, item.path, margin, from_goal[goal])
        scans[scan] = ScanInfo(graph.number_of_nodes(), _levels(paths, scan, set(graph)) if levels else None)
    return scans, goals


def _mean(values: Sequence[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _spread(values: Sequence[int]) -> dict | None:
    return {"mean": _mean(values), "min": min(values), "max": max(values)} if values else None


def split_stats(items: Sequence[R2RItem], goals: Sequence[PathGoal | None], scans: dict[str, ScanInfo]) -> dict:
    """The statistics of one split (see the module docstring); ``goals[i]`` belongs to ``items[i]``."""
    used = sorted({it.scan for it in items})
    texts = [t for it in items for t in it.instructions]
    given = [g for g in goals if g is not None]
    levels = [scans[s].levels for s in used if scans[s].levels is not None]
    return {
        "scans": len(used),
        "paths": len(items),
        "instructions": len(texts),
        "paths_with_goal": len(given),
        "viewpoints_per_scan": _spread([scans[s].included for s in used]),
        "distance_m": _mean([g.distance_m for g in given]),
        "path_edges": _mean([g.edges for g in given]),
        "within_margin": _mean([g.within_margin for g in given]),
        "vocabulary": vocabulary(texts),
        "opening_share": opening_share(texts),
        "duplicate_instructions": duplicate_instructions(items),
        "levels_per_scan": _spread(levels),
    }


def compute_task_stats(world: str | os.PathLike, levels: bool = False) -> dict:
    """``{"world", "margin_m", "datasets": {dataset: {split: split_stats}}, "reference": REAL_STATS}``."""
    files = read_world_tasks(world)
    scans, goals = measure_paths(world, files, levels=levels)
    datasets: dict[str, dict] = {}
    for f in files:
        datasets.setdefault(f.dataset, {})[f.split] = split_stats(f.items, goals[(f.dataset, f.split)], scans)
    return {"world": str(world), "margin_m": SUCCESS_MARGIN_M, "datasets": datasets, "reference": REAL_STATS}


# ----------------------------------------------------------------------------------------------------------------
# Rendering


def _int(n) -> str:
    return "-" if n is None else f"{n:,}"


def _num(x, digits: int = 1) -> str:
    return "-" if x is None else f"{x:,.{digits}f}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _spread_text(s: dict | None) -> str:
    return "-" if s is None else f"{s['mean']:.1f} ({s['min']}-{s['max']})"


def _rows(s: dict, ref: dict, split: str) -> list[tuple[str, str, str]]:
    counts = ref.get("splits", {}).get(split, {})
    vps = ref.get("viewpoints_per_scan")
    no_goal = "- (no goal in the file)" if s["paths_with_goal"] == 0 else None
    rows = [
        ("scans", _int(s["scans"]), _int(counts.get("scans"))),
        ("paths", _int(s["paths"]), _int(counts.get("paths"))),
        ("instructions", _int(s["instructions"]), _int(counts.get("instructions"))),
        ("included viewpoints per scan, mean (min-max)", _spread_text(s["viewpoints_per_scan"]),
         "-" if vps is None else f"{vps['mean']:.1f} ({vps['total']:,} over {vps['scans']} scans)"),
        ("start-goal shortest distance, m (mean)", no_goal or _num(s["distance_m"]), _num(ref.get("distance_m"))),
        ("path edges (mean)", no_goal or _num(s["path_edges"]), _num(ref.get("path_edges"))),
        ("viewpoints within 3 m of the goal (random-stop success)", no_goal or _pct(s["within_margin"]),
         "-" if ref.get("within_margin") is None else f"{100 * ref['within_margin']:.0f} %"),
        ("vocabulary (distinct lower-cased words)", _int(s["vocabulary"]), _int(ref.get("vocabulary"))),
        (f"instructions opening with a top-{TOP_OPENINGS} {OPENING_WORDS}-word opening", _pct(s["opening_share"]),
         "-" if ref.get("opening_share") is None else f"{100 * ref['opening_share']:.0f} %"),
        ("duplicate instructions within a path", _int(s["duplicate_instructions"]), "-"),
    ]
    if s["levels_per_scan"] is not None:
        rows.append(("levels per scan, mean (min-max)", _spread_text(s["levels_per_scan"]), "-"))
    return rows


def format_tables(stats: dict, reference: bool = True) -> str:
    """One markdown table per dataset and split: the statistic, this world's value and (with ``reference``) the
    real benchmark's beside it."""
    out = []
    for dataset, splits in stats["datasets"].items():
        ref = stats["reference"].get(dataset, {})
        for split, s in splits.items():
            head = ["statistic", "this world"] + ([f"real {dataset} / Matterport3D"] if reference else [])
            lines = [f"## {dataset} {split}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for row in _rows(s, ref, split):
                lines.append("| " + " | ".join(row[:len(head)]) + " |")
            if s["paths_with_goal"] == 0:
                lines += ["", f"{dataset}_{split}.json gives only start viewpoints (the official test shape): "
                              "the goal statistics are skipped."]
            elif s["paths_with_goal"] < s["paths"]:
                lines += ["", f"goal statistics over the {s['paths_with_goal']} of {s['paths']} paths that give "
                              "a goal."]
            out.append("\n".join(lines))
    legend = (f"Goal = the last viewpoint of a path; distances are shortest paths over the navigation graph, "
              f"margin {stats['margin_m']:g} m. The real column gives whole-dataset numbers, except the counts.")
    return "\n\n".join([*out, legend])


def write_stats_json(path: str | os.PathLike, stats: dict) -> None:
    """Write the statistics as JSON (atomic: a temporary file, then a rename)."""
    write_text_atomic(path, json.dumps(stats, indent=1, sort_keys=True, allow_nan=False) + "\n")
