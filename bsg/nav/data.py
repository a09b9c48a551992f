"""R2R / REVERIE / R4R episodes: one per instruction, validated against the world's nav graphs.

The three datasets differ only in a small :class:`TaskSpec` (file prefix, reader, whether the goal is an
object, the default action budget); everything downstream (env, metrics, baselines) is shared.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from bsg.nav.world import NAV_SPLITS, NavWorld
from m3d2.errors import FormatError, InputError
from m3d2.io.tasks import R2RItem, read_r2r, read_reverie

AUG_SPLIT = "train_aug"  # tasks/<PREFIX>_train_aug.json: extra train-only instructions (m3d2 synth --aug-paths)


@dataclass(frozen=True)
class TaskSpec:
    """What distinguishes one instruction dataset from another."""

    name: str
    file_prefix: str
    reader: Callable[..., list[R2RItem]]
    object_goal: bool
    path_factor: int = 1  # its paths' length against R2R's: the action budgets scale by it (R4R joins two paths)
    follows_path: bool = False  # success is the path, not its end: the demonstrator leads along the reference path

    @property
    def max_actions(self) -> int:
        """The baselines' action budget: R2R's 15 (the paper's and DUET's) times ``path_factor``."""
        return 15 * self.path_factor


DATASETS = {
    "r2r": TaskSpec("r2r", "R2R", read_r2r, object_goal=False),
    "reverie": TaskSpec("reverie", "REVERIE", read_reverie, object_goal=True),
    "r4r": TaskSpec("r4r", "R4R", read_r2r, object_goal=False, path_factor=2, follows_path=True),
}


@dataclass(frozen=True)
class Episode:
    """One instruction with its reference path (viewpoint ids; only the start on a test split).

    ``heading`` is the start heading (radians, simulator convention). For REVERIE ``obj_id`` is the target
    object and ``goal_viewpoints`` the viewpoints that see it; for R2R/R4R they are None / empty.
    """

    instr_id: str
    scan: str
    path: tuple[str, ...]
    heading: float
    instruction: str
    path_id: int | None
    has_goal: bool
    obj_id: int | None = None
    goal_viewpoints: frozenset[str] = frozenset()

    @property
    def start(self) -> str:
        return self.path[0]

    @property
    def goal(self) -> str:
        """The last reference viewpoint (InputError on a split without goals)."""
        if not self.has_goal:
            raise InputError(f"instruction {self.instr_id}: this split has no reference path (test split?)")
        return self.path[-1]


def get_spec(dataset: str) -> TaskSpec:
    try:
        return DATASETS[dataset.lower()]
    except KeyError:
        raise InputError(f"unknown dataset '{dataset}' (choose from {', '.join(DATASETS)})") from None


def _validate(world: NavWorld, path, i: int, item: R2RItem) -> None:
    where = f"[{i}].{{}} ({item.label})"
    if not world.has_scan(item.scan):
        raise FormatError(path, None, where.format("scan"),
                          f"a scan with {world.paths.connectivity(item.scan).name}", item.scan)
    graph = world.graph(item.scan)
    for k, vp in enumerate(item.path):
        if vp not in graph.index:
            raise FormatError(path, None, where.format(f"path[{k}]"),
                              f"an included viewpoint of scan {item.scan}", vp)
    idx = graph.indices(item.path)
    for k in range(len(idx) - 1):
        if not graph.has_edge(idx[k], idx[k + 1]):
            raise FormatError(path, None, where.format(f"path[{k + 1}]"),
                              f"a neighbour of {item.path[k]} in the nav graph", item.path[k + 1])


def load_episodes(world: NavWorld, dataset: str, split: str) -> list[Episode]:
    """Read ``tasks/<PREFIX>_<split>.json`` and expand it to one :class:`Episode` per instruction (file order).

    Validates that every scan has a connectivity file, every reference viewpoint is an included node, consecutive
    reference viewpoints are joined by an edge, and (REVERIE) the target object is visible from some viewpoint;
    errors name the task file, the entry and the field. A file without instructions is an error.
    """
    spec = get_spec(dataset)
    if split not in NAV_SPLITS + (AUG_SPLIT,):
        raise InputError(f"unknown split '{split}' (choose from {', '.join(NAV_SPLITS)})")
    path = world.paths.task(spec.file_prefix, split)
    if not path.exists():
        raise InputError(f"{path}: no {spec.file_prefix} file for split '{split}'")
    episodes = _read_episodes(world, spec, path)
    if not episodes:  # nothing to train on, navigate or score: a file emptied by mistake, not an empty result
        raise FormatError(path, None, "instructions", f"at least one {spec.file_prefix} instruction", "none")
    return episodes


def load_references(world: NavWorld, dataset: str, split: str) -> list[Episode]:
    """The episodes of ``split`` with their reference paths, for scoring: those of :func:`load_episodes`, or, where
    the task file hides the goals (a test split) and the world has ``answers/<PREFIX>_<split>.json`` (``m3d2 synth``
    writes it), the answers file's, which must hold the task file's instructions in its order with the same starts.
    Without an answers file the hidden episodes are returned as they are (scoring them is then an error)."""
    episodes = load_episodes(world, dataset, split)
    spec = get_spec(dataset)
    answers = world.paths.answer(spec.file_prefix, split)
    if all(ep.has_goal for ep in episodes) or not answers.exists():
        return episodes
    full = _read_episodes(world, spec, answers)
    task = world.paths.task(spec.file_prefix, split).name
    if len(full) != len(episodes):
        raise FormatError(answers, None, "entries", f"the {len(episodes)} instructions of {task}",
                          f"{len(full)} instructions")
    for i, (ep, ref) in enumerate(zip(episodes, full)):
        if (ref.instr_id, ref.scan, ref.start, ref.instruction) != (ep.instr_id, ep.scan, ep.start, ep.instruction):
            raise FormatError(answers, None, f"instruction {i} ({ref.instr_id})",
                              f"{task}'s instruction {ep.instr_id} (same scan, start and text)", "another one")
        if not ref.has_goal:
            raise FormatError(answers, None, f"instruction {ref.instr_id}", "a full reference path", "its start only")
    return full


def _read_episodes(world: NavWorld, spec: TaskSpec, path) -> list[Episode]:
    episodes: list[Episode] = []
    for i, item in enumerate(spec.reader(path)):
        _validate(world, path, i, item)
        has_goal = item.distance is not None or len(item.path) > 1
        obj_id, goals = None, frozenset()
        if spec.object_goal and getattr(item, "obj_id", None) is not None:
            obj_id = item.obj_id
            goals = world.object_viewpoints(item.scan, obj_id)
            if not goals:
                raise FormatError(path, None, f"[{i}].objId ({item.label})",
                                  f"an object visible from some viewpoint in {world.bboxes_source.name}", obj_id)
        elif spec.object_goal:
            has_goal = False
        for j, text in enumerate(item.instructions):
            episodes.append(Episode(
                instr_id=item.instr_id(j), scan=item.scan, path=tuple(item.path), heading=item.heading,
                instruction=text, path_id=item.path_id, has_goal=has_goal, obj_id=obj_id, goal_viewpoints=goals,
            ))
    return episodes


INSTRUCTION_MODES = ("given", "shuffled")


def _shift_derangement(groups: list, labels: list, rng: np.random.Generator) -> dict | None:
    """``groups[i] -> groups[j]`` with ``labels[j] != labels[i]`` for every i, drawn with ``rng``, or None when none
    exists (a label on more than half of the groups). The groups are laid out label by label (labels and members in
    random order) and each takes the one ``m`` places further on, m = the largest label's count: a label's block
    never reaches itself when 2 m <= n."""
    n = len(groups)
    by_label: dict = {}
    for g, lab in zip(groups, labels):
        by_label.setdefault(lab, []).append(g)
    m = max((len(v) for v in by_label.values()), default=0)
    if n < 2 or 2 * m > n:
        return None
    order = []
    for k in rng.permutation(len(by_label)):
        block = list(by_label.values())[k]
        order += [block[i] for i in rng.permutation(len(block))]
    return {order[i]: order[(i + m) % n] for i in range(n)}


def path_groups(episodes: Sequence[Episode]) -> dict[tuple[str, str], list[int]]:
    """The episodes of each path: (scan, instr_id without its last ``_<j>``) -> their indices, in order. One path's
    instructions share the id prefix (``<path_id>_<j>`` R2R, ``<path_id>_<objId>_<j>`` REVERIE)."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i, ep in enumerate(episodes):
        groups.setdefault((ep.scan, ep.instr_id.rsplit("_", 1)[0]), []).append(i)
    return groups


def shuffle_instructions(episodes: list[Episode], seed: int = 0) -> list[Episode]:
    """The vision-only probe (Thomason et al., NAACL 2019, "Shifting the Baseline"): every episode keeps its id,
    start, heading and reference path but reads the instructions of another path of the same scan, one with another
    goal (viewpoint, or target object on REVERIE; on a split that hides its goals, another path), a seeded
    derangement of the paths; instruction j takes the other path's instruction j mod its count. An agent that
    follows the language loses success on these; one that scores the same ignores it. Scans where no such
    derangement exists (one path, or one goal on most of its paths) draw from a pool of those scans' paths instead;
    InputError when even the pool has none."""
    groups = path_groups(episodes)

    def goal(key):
        ep = episodes[groups[key][0]]
        return ep.obj_id if ep.obj_id is not None else ep.path[-1] if ep.has_goal else key

    rng = np.random.default_rng(seed)
    source: dict[tuple, tuple] = {}
    pool = []
    for scan in sorted({k[0] for k in groups}):
        keys = [k for k in groups if k[0] == scan]
        mapping = _shift_derangement(keys, [goal(k) for k in keys], rng)
        if mapping is None:
            pool += keys
        else:
            source |= mapping
    if pool:
        mapping = _shift_derangement(pool, [(k[0], goal(k)) for k in pool], rng)
        if mapping is None:
            raise InputError(
                f"cannot shuffle the instructions: {len(pool)} path(s) of scan(s) "
                f"{', '.join(sorted({k[0] for k in pool}))} and no other path with another goal to take them from"
            )
        source |= mapping
    out = list(episodes)
    for key, members in groups.items():
        donor = groups[source[key]]
        for j, i in enumerate(members):
            out[i] = replace(episodes[i], instruction=episodes[donor[j % len(donor)]].instruction)
    return out


def add_task_arguments(parser: argparse.ArgumentParser, *, split_default: str | None = "val_unseen") -> None:
    """The ``--data``, ``--dataset`` and ``--split`` options shared by the navigation commands."""
    parser.add_argument("--data", required=True, help="folder holding connectivity/ and tasks/ (m3d2 synth --out)")
    parser.add_argument("--dataset", required=True, choices=sorted(DATASETS), help="instruction dataset")
    parser.add_argument("--split", default=split_default, required=split_default is None, choices=NAV_SPLITS,
                        help=f"split (default {split_default})")
