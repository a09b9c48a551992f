"""``bsg make-r4r``: R4R from R2R by the published rule (google-research ``r4r_generate_data.py``).

For every ordered pair (first, second) of distinct R2R paths of the same scan whose shortest-path distance from
the end of the first to the start of the second is at most ``threshold`` (3.0 m), the R4R path is
``first.path[:-1] + shortest_path(first end, second start) + second.path[1:]``, its distance the sum of the two
distances and the link, its instructions every concatenation ``a + b`` (3 x 3 = 9), its heading the first's, its
``path_id`` the running output index. Extra keys as published: ``shortest_path_distance``, ``shortest_path``
(start to end), ``first_path_id``, ``second_path_id``. Scans are visited in order of first appearance, pairs in
file order; the published script also pairs a path with itself, which never passes the threshold on real R2R
(paths are at least 5 m) and is excluded here. The optional cap ``max_per_scan`` keeps a seeded uniform sample
of each scan's pairs (in their original order); without it (the default) the output is the published set.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
from tqdm import tqdm

from bsg.nav.world import NAV_SPLITS, NavWorld
from m3d2.errors import FormatError, InputError
from m3d2.io.tasks import R2RItem, read_r2r, write_r2r

THRESHOLD_M = 3.0


def _pairs(graph, items: Sequence[R2RItem], threshold: float) -> list[tuple[int, int]]:
    ends = np.array(graph.indices(item.path[-1] for item in items))
    starts = np.array(graph.indices(item.path[0] for item in items))
    close = graph.dist[np.ix_(ends, starts)] <= threshold  # (first, second)
    np.fill_diagonal(close, False)
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(close))]  # row-major = file order of (first, second)


def make_r4r(world: NavWorld, items: Sequence[R2RItem], threshold: float = THRESHOLD_M,
             max_per_scan: int | None = None, seed: int = 0) -> list[R2RItem]:
    """Join R2R items into R4R items (see the module docstring); items need a distance (not the test split)."""
    by_scan: dict[str, list[R2RItem]] = {}
    for item in items:
        if item.distance is None:
            raise InputError(f"path_id {item.path_id}: R4R needs full R2R paths with a distance (not the test split)")
        by_scan.setdefault(item.scan, []).append(item)
    out: list[R2RItem] = []
    rng = np.random.default_rng(seed)
    for scan, group in tqdm(by_scan.items(), desc="make-r4r", unit="scan", disable=None, leave=False):
        graph = world.graph(scan)
        pairs = _pairs(graph, group, threshold)
        if max_per_scan is not None and len(pairs) > max_per_scan:
            keep = np.sort(rng.choice(len(pairs), size=max_per_scan, replace=False))
            pairs = [pairs[k] for k in keep]
        for i, j in pairs:
            first, second = group[i], group[j]
            a, b = graph.index[first.path[-1]], graph.index[second.path[0]]
            link = [graph.ids[k] for k in graph.shortest_path(a, b)]
            path = list(first.path[:-1]) + link + list(second.path[1:])
            s, t = graph.index[path[0]], graph.index[path[-1]]
            out.append(R2RItem(
                path_id=len(out), scan=scan, path=path, heading=first.heading,
                instructions=[x + y for x in first.instructions for y in second.instructions],
                distance=float(first.distance + graph.dist[a, b] + second.distance),
                extra={"shortest_path_distance": float(graph.dist[s, t]),
                       "shortest_path": [graph.ids[k] for k in graph.shortest_path(s, t)],
                       "first_path_id": first.path_id, "second_path_id": second.path_id},
            ))
    return out


def _check_viewpoints(world: NavWorld, path, items: Sequence[R2RItem]) -> None:
    for i, item in enumerate(items):
        if not world.has_scan(item.scan):
            raise FormatError(path, None, f"[{i}].scan (path_id {item.path_id})", "a scan with a connectivity file",
                              item.scan)
        graph = world.graph(item.scan)
        for k, vp in enumerate(item.path):
            if vp not in graph.index:
                raise FormatError(path, None, f"[{i}].path[{k}] (path_id {item.path_id})",
                                  f"an included viewpoint of scan {item.scan}", vp)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="folder holding connectivity/ and tasks/R2R_<split>.json")
    parser.add_argument("--splits", nargs="+", choices=[s for s in NAV_SPLITS if s != "test"],
                        help="R2R splits to convert (default: every non-test R2R split present)")
    parser.add_argument("--threshold", type=float, default=THRESHOLD_M,
                        help="largest end-to-start distance joined, metres (default 3.0)")
    parser.add_argument("--max-per-scan", type=int, help="keep a seeded sample of at most N joined paths per scan")
    parser.add_argument("--seed", type=int, default=0, help="seed of the --max-per-scan sample (default 0)")


def run(args: argparse.Namespace) -> int:
    world = NavWorld(args.data)
    splits = args.splits or [s for s in NAV_SPLITS if s != "test" and world.paths.task("R2R", s).exists()]
    if not splits:
        raise InputError(f"{world.paths.tasks_dir}: no R2R_<split>.json to convert")
    if args.max_per_scan is not None and args.max_per_scan < 1:
        raise InputError("--max-per-scan must be >= 1")
    for split in splits:
        src = world.paths.task("R2R", split)
        if not src.exists():
            raise InputError(f"{src}: missing")
        items = read_r2r(src)
        _check_viewpoints(world, src, items)
        out = make_r4r(world, items, args.threshold, args.max_per_scan, args.seed)
        dst = world.paths.task("R4R", split)
        write_r2r(dst, out)
        n_instr = sum(len(item.instructions) for item in out)
        print(f"{split}: {len(items)} R2R paths -> {len(out)} R4R paths ({n_instr} instructions) -> {dst}")
    return 0
