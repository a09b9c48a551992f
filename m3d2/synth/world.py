"""``m3d2 synth``: write a procedural world in the raw Matterport3D, connectivity and R2R/REVERIE formats.

One house per task (``--workers`` processes); every house draws from its own random streams derived from
``(seed, house index)``, so the output bytes depend only on the seed and the configuration.
"""

from __future__ import annotations

import json
import os
import string
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import networkx as nx
import numpy as np
from tqdm import tqdm

from m3d2 import __version__
from m3d2.annotations import SPLITS
from m3d2.io.atomic import write_text_atomic
from m3d2.io.conf import write_conf
from m3d2.io.connectivity import write_connectivity, write_scans_txt
from m3d2.io.house import write_house
from m3d2.io.images import ImageWriter, color_image_name, depth_image_name
from m3d2.io.layout import ScanPaths, WorldPaths
from m3d2.io.ply import write_house_ply
from m3d2.io.tasks import BBoxEntry, hide_goal, write_bboxes, write_r2r, write_reverie
from m3d2.synth.catalog import LEVEL_STRUCTURE, STRUCTURE
from m3d2.synth.instructions import HouseTasks, view_boxes
from m3d2.synth.layout import Layout, generate_layout
from m3d2.synth.navgraph import connectivity_nodes, navigation_graph
from m3d2.synth.plan import generate_large_layout
from m3d2.synth.records import Panorama, conf_records, house_records, mesh_records
from m3d2.synth.render import Renderer, assemble, cast_threads, pixels_by_object
from m3d2.synth.rig import panorama_rig, sample_intrinsics
from m3d2.synth.sampling import LANGUAGES, sample_r2r, sample_reverie

TASK_SPLITS = ("train", "val_seen", "val_unseen", "test")
HIDDEN_SPLITS = ("test",)  # written as the official test files are: each path's start only
MIN_INCLUDED = 8
MIN_INCLUDED_LARGE, MAX_INCLUDED_LARGE = 60, 150  # real scans: about 117 included viewpoints on average
PLANS = ("small", "large")


@dataclass(frozen=True)
class SynthConfig:
    """Everything that determines the generated world."""

    houses: int = 10
    seed: int = 0
    width: int = 320
    height: int = 256
    jpeg_quality: int = 90
    r2r_paths_per_house: int = 40
    reverie_paths_per_house: int = 20
    aug_paths_per_house: int = 0  # extra train-only R2R paths per train house (REVERIE: half as many), own RNG stream
    val_seen_fraction: float = 0.15
    viewpoint_spacing: float = 1.7
    viewpoint_refill: float | None = None  # large plans: a second viewpoint fill at this fraction of the spacing
    max_edge: float = 3.0
    edge_prune: float | None = None  # drop an edge a-b when a viewpoint joined to both is nearer to each (navgraph)
    visible_fraction: float = 0.002  # of one image's pixels, summed over the 18 images, to count as seen
    plan: str = "small"  # houses: "small" (4-6 rooms, the demo's) or "large" (corridor plans, 1-2 storeys)
    two_storeys: float = 0.5  # share of the large houses with a second storey (joined by a staircase)
    language: str = "templates"  # instructions: "templates" (the demo's fixed phrasings) or "grammar" (generative)
    r2r_hops: tuple[int, int] = (3, 6)  # edges of an R2R path (min, max); R2R: 4-6 (5-7 viewpoints)
    r2r_distance: tuple[float, float] = (3.0, 1000.0)  # shortest start-goal distance of an R2R path (min, max), m
    reverie_hops: tuple[int, int] = (2, 6)


# ``m3d2 synth --preset NAME``: the configuration fields a preset sets (explicit options override them).
PRESETS: dict[str, dict] = {
    "demo": {},  # the dataclass defaults: 10 small houses, templated instructions, the tests' world
    "benchmark": {  # as hard as R2R: real house sizes, R2R's path rule, a generative grammar
        "houses": 60,
        "width": 160,
        "height": 128,
        "plan": "large",
        "two_storeys": 0.6,
        # Viewpoints about 1.8 m apart with no gap over 2.7 m; an edge joins neighbours, never across a third
        # viewpoint: paths of R2R's 4-6 edges then cover 8.5 m (R2R 9.5) and the random and forward baselines
        # score within 1.3x of theirs on real R2R (README, benchmark preset).
        "viewpoint_spacing": 1.8,
        "viewpoint_refill": 0.75,
        "max_edge": 3.2,
        "edge_prune": 1.1,
        "language": "grammar",
        # R2R: shortest paths of 4-6 edges (5-7 viewpoints), at least 5 m (Anderson et al. 2018, section 3.2)
        "r2r_hops": (4, 6),
        "r2r_distance": (5.0, 1000.0),
        "reverie_hops": (4, 6),
    },
}


def preset_config(name: str, **overrides) -> SynthConfig:
    """The configuration of a preset, with ``overrides`` (fields of SynthConfig) applied on top."""
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {', '.join(PRESETS)}, got {name!r}")
    return SynthConfig(**{**PRESETS[name], **overrides})


def scan_ids(seed: int, n: int) -> list[str]:
    """``n`` distinct 11-character ids in the style of the real scan ids (``[0-9A-Za-z]``)."""
    alphabet = np.array(list(string.digits + string.ascii_letters))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5CA9]))
    out: list[str] = []
    while len(out) < n:
        s = "".join(alphabet[rng.integers(len(alphabet), size=11)])
        if s not in out:
            out.append(s)
    return out


def house_splits(n: int) -> list[str]:
    """Split of each house index: about 70 / 15 / 15 % train / val_unseen / test, each non-empty when n >= 3."""
    if n < 3:
        return ["train"] * n
    n_val = n_test = max(1, int(0.15 * n + 0.5))
    return ["train"] * (n - n_val - n_test) + ["val_unseen"] * n_val + ["test"] * n_test


def _held_out(n: int, fraction: float) -> int:
    """How many of ``n`` train-house paths go to val_seen: the fraction, but at least one when n >= 2."""
    return 0 if n < 2 else max(1, int(round(fraction * n)))


def _main_color(obj) -> np.ndarray:
    """Albedo of the object's largest part (what an instruction may call its colour)."""
    return max(obj.parts, key=lambda p: p.area).color if obj.parts else np.zeros(3)


def _streams(seed: int, house_index: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence([seed, house_index]).spawn(5)]


def _check(cfg: SynthConfig) -> None:
    if cfg.plan not in PLANS:
        raise ValueError(f"plan: expected one of {', '.join(PLANS)}, got {cfg.plan!r}")
    if cfg.language not in LANGUAGES:
        raise ValueError(f"language: expected one of {', '.join(LANGUAGES)}, got {cfg.language!r}")


def _connected_layout(rng: np.random.Generator, cfg: SynthConfig, house_index: int) -> tuple:
    """A layout whose navigation graph includes an acceptable number of viewpoints (up to 20 draws): (layout,
    mesh, renderer, visible, unobstructed, included), the last three as :func:`navigation_graph` returns them."""
    min_included, max_included = (
        (MIN_INCLUDED, 10**9) if cfg.plan == "small" else (MIN_INCLUDED_LARGE, MAX_INCLUDED_LARGE)
    )
    for _ in range(20):
        if cfg.plan == "small":
            layout = generate_layout(rng, cfg.viewpoint_spacing)
        else:
            layout = generate_large_layout(rng, cfg.viewpoint_spacing, cfg.two_storeys, cfg.viewpoint_refill)
        mesh = assemble(layout.objects)
        renderer = Renderer(mesh)
        visible, unobstructed, included = navigation_graph(
            renderer, layout.viewpoints, layout.camera_heights, cfg.max_edge, cfg.edge_prune
        )
        if min_included <= included.sum() <= max_included:
            return layout, mesh, renderer, visible, unobstructed, included
    raise RuntimeError(f"house {house_index}: no layout with {min_included}-{max_included} connected viewpoints")


def _render_panoramas(
    renderer: Renderer,
    layout: Layout,
    names: list[str],
    rng_rig: np.random.Generator,
    sp: ScanPaths,
    cfg: SynthConfig,
    scan: str,
    progress: bool,
) -> tuple[list[Panorama], dict[int, dict[int, BBoxEntry]]]:
    """Render and write the images of every viewpoint: (its panoramas, {viewpoint: {object: BBoxEntry}} of the
    objects each panorama sees)."""
    W, H = cfg.width, cfg.height
    intrinsics = sample_intrinsics(rng_rig, W, H)
    structure = {k for k, o in enumerate(layout.objects) if o.name in STRUCTURE or o.name in LEVEL_STRUCTURE}
    min_pixels = cfg.visible_fraction * W * H
    panoramas, seen = [], {}
    sp.color_dir.mkdir(parents=True, exist_ok=True)
    sp.depth_dir.mkdir(parents=True, exist_ok=True)
    bar = tqdm(range(len(names)), desc=f"{scan} viewpoints", leave=False, disable=not progress)
    # The images of a viewpoint go to one buffer (object ids, hit points as x, y, z rows); a background thread
    # encodes and writes the files while the next view renders. In a pool worker the casts use one thread.
    renderer.nthreads = cast_threads()
    npix, ids, pts = W * H, None, None
    with ImageWriter(threads=1) as writer:
        for v in bar:
            center = layout.viewpoints[v]
            offset, cams = panorama_rig(rng_rig, center, intrinsics)
            panoramas.append(Panorama(names[v], layout.viewpoint_rooms[v], center, offset, cams))
            if ids is None or len(ids) != len(cams) * npix:
                ids = np.empty(len(cams) * npix, np.int32)
                pts = np.empty((3, len(cams) * npix), np.float32)
            for i, cam in enumerate(cams):
                view = slice(i * npix, (i + 1) * npix)
                rgb, depth = renderer.render_view(cam.K, cam.cam_to_world, W, H, ids[view], pts[:, view])
                color_path = sp.color_dir / color_image_name(names[v], cam.camera, cam.yaw)
                depth_path = sp.depth_dir / depth_image_name(names[v], cam.camera, cam.yaw)
                writer.view(color_path, rgb, depth_path, depth, cfg.jpeg_quality)
            counts = np.bincount(ids + 1, minlength=len(layout.objects) + 1)[1:]  # id -1: nothing hit
            wanted = [k for k in np.nonzero(counts >= min_pixels)[0] if k not in structure]
            entries = {}
            for k, hit in zip(wanted, pixels_by_object(ids, wanted)):
                hit = hit[:: max(1, len(hit) // 4000)]
                pos, boxes = view_boxes(np.ascontiguousarray(pts[:, hit].T, dtype=np.float64) - center)
                if pos:
                    entries[int(k)] = BBoxEntry(layout.objects[k].name, pos, boxes)
            seen[v] = entries
    return panoramas, seen


def _house_tasks(
    scan: str,
    names: list[str],
    layout: Layout,
    included: np.ndarray,
    unobstructed: np.ndarray,
    seen: dict[int, dict[int, BBoxEntry]],
) -> HouseTasks:
    """What the task samplers read of the house: its included viewpoints joined by unobstructed edges (weighted
    by length), rooms, and objects with their colours and sizes."""
    graph = nx.Graph()
    idx = np.nonzero(included)[0]
    graph.add_nodes_from(int(i) for i in idx)
    for i in idx:
        for j in idx:
            if i < j and unobstructed[i, j]:
                graph.add_edge(
                    int(i), int(j), weight=float(np.linalg.norm(layout.viewpoints[i] - layout.viewpoints[j]))
                )
    return HouseTasks(
        scan,
        names,
        layout.viewpoints,
        layout.viewpoint_rooms,
        included,
        graph,
        [r.type for r in layout.rooms],
        [o.name for o in layout.objects],
        [o.region for o in layout.objects],
        np.array([o.box()[:3] for o in layout.objects]),
        seen,
        object_colors=np.array([_main_color(o) for o in layout.objects]),
        object_sizes=np.array([o.local_hi - o.local_lo for o in layout.objects]),
        room_levels=[r.level for r in layout.rooms],
    )


def _house_task_items(
    tasks: HouseTasks, rng_tasks: np.random.Generator, house_index: int, split: str, cfg: SynthConfig
) -> dict:
    """The house's R2R and REVERIE items by split ("r2r", "reverie"), the hidden split's full entries ("answers")
    and the train houses' augmentation ("aug": (R2R, REVERIE), from a stream of its own)."""
    base = (house_index + 1) * 10000
    r2r_kw = {"hops": tuple(cfg.r2r_hops), "distance": tuple(cfg.r2r_distance), "language": cfg.language}
    rev_kw = {"hops": tuple(cfg.reverie_hops), "language": cfg.language}
    r2r = sample_r2r(tasks, rng_tasks, cfg.r2r_paths_per_house, base, **r2r_kw)
    reverie = sample_reverie(tasks, rng_tasks, cfg.reverie_paths_per_house, base + 5000, **rev_kw)
    answers = {}
    if split in HIDDEN_SPLITS:  # tasks/ gets the official form (start only), answers/ the full entries
        answers = {"r2r": {split: r2r}, "reverie": {split: reverie}}
        r2r, reverie = [hide_goal(it) for it in r2r], [hide_goal(it) for it in reverie]
    if split == "train":
        n_vs = _held_out(len(r2r), cfg.val_seen_fraction)
        m_vs = _held_out(len(reverie), cfg.val_seen_fraction)
        r2r_by = {"train": r2r[: len(r2r) - n_vs], "val_seen": r2r[len(r2r) - n_vs :]}
        rev_by = {"train": reverie[: len(reverie) - m_vs], "val_seen": reverie[len(reverie) - m_vs :]}
    else:
        r2r_by, rev_by = {split: r2r}, {split: reverie}
    aug_r2r, aug_rev = [], []
    if split == "train" and cfg.aug_paths_per_house > 0:  # a stream of its own: the official splits do not change
        rng_aug = np.random.default_rng(np.random.SeedSequence([cfg.seed, house_index, 0xA06]))
        aug_base = 1_000_000 + house_index * 10000
        aug_r2r = sample_r2r(tasks, rng_aug, cfg.aug_paths_per_house, aug_base, **r2r_kw)
        aug_rev = sample_reverie(tasks, rng_aug, max(1, cfg.aug_paths_per_house // 2), aug_base + 5000, **rev_kw)
    return {"r2r": r2r_by, "reverie": rev_by, "answers": answers, "aug": (aug_r2r, aug_rev)}


def synth_house(root: str, scan: str, house_index: int, split: str, cfg: SynthConfig, progress: bool = False) -> dict:
    """Generate and write one house. Returns its tasks, BBoxes entries and a summary."""
    rng_layout, rng_rig, rng_records, rng_tasks, rng_names = _streams(cfg.seed, house_index)
    paths = WorldPaths(root)
    sp = paths.scan(scan)
    layout, mesh, renderer, visible, unobstructed, included = _connected_layout(rng_layout, cfg, house_index)
    names = [rng_names.bytes(16).hex() for _ in range(len(layout.viewpoints))]
    panoramas, seen = _render_panoramas(renderer, layout, names, rng_rig, sp, cfg, scan, progress)

    house = house_records(rng_records, scan, layout, mesh, panoramas, cfg.width, cfg.height)
    write_house(sp.house, house)
    write_house_ply(sp.ply, mesh_records(layout, mesh, house))
    write_conf(sp.conf, conf_records(panoramas))
    offsets = np.array([p.heading_offset for p in panoramas])
    nodes = connectivity_nodes(
        names, layout.viewpoints, offsets, layout.camera_heights, visible, unobstructed, included
    )
    write_connectivity(paths.connectivity(scan), nodes)

    tasks = _house_tasks(scan, names, layout, included, unobstructed, seen)
    items = _house_task_items(tasks, rng_tasks, house_index, split, cfg)
    summary = {
        "scan": scan,
        "split": split,
        "viewpoints": len(names),
        "included": int(included.sum()),
        "objects": len(layout.objects),
        "faces": int(len(mesh.faces)),
        "rooms": [r.type for r in layout.rooms],
        "levels": len({r.level for r in layout.rooms}),
    }
    bboxes = {(scan, names[v]): entries for v, entries in seen.items() if entries}
    return {**items, "bboxes": bboxes, "summary": summary}


def synth_world(root: str | os.PathLike, cfg: SynthConfig, workers: int = 1, progress: bool = True) -> dict:
    """Write the whole world under ``root``. Returns the summary that is also written to ``root/synth.json``."""
    _check(cfg)
    root = str(root)
    paths = WorldPaths(root)
    scans = scan_ids(cfg.seed, cfg.houses)
    splits = house_splits(cfg.houses)
    jobs = [(root, scan, i, splits[i], cfg) for i, scan in enumerate(scans)]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            futures = [pool.submit(synth_house, *job) for job in jobs]
            results = [f.result() for f in tqdm(futures, desc="houses", disable=not progress)]
    else:
        results = [synth_house(*job, progress=progress) for job in tqdm(jobs, desc="houses", disable=not progress)]

    write_scans_txt(paths.connectivity_dir / "scans.txt", scans)
    for split in SPLITS:
        listed = [s for s, sp in zip(scans, splits) if sp == split]
        write_text_atomic(paths.splits_dir / f"{split}.txt", "".join(f"{s}\n" for s in listed))
    for split in TASK_SPLITS:
        write_r2r(paths.task("R2R", split), [it for r in results for it in r["r2r"].get(split, [])])
        write_reverie(paths.task("REVERIE", split), [it for r in results for it in r["reverie"].get(split, [])])
    for split in HIDDEN_SPLITS:  # the reference paths the test files hide, for scoring the test split locally
        for prefix, key, write in (("R2R", "r2r", write_r2r), ("REVERIE", "reverie", write_reverie)):
            write(paths.answer(prefix, split), [it for r in results for it in r["answers"].get(key, {}).get(split, [])])
    if cfg.aug_paths_per_house > 0:  # speaker-style augmentation: train houses only, the train_aug pseudo-split
        write_r2r(paths.task("R2R", "train_aug"), [it for r in results for it in r["aug"][0]])
        write_reverie(paths.task("REVERIE", "train_aug"), [it for r in results for it in r["aug"][1]])
    bboxes = {}
    for r in results:
        bboxes.update(r["bboxes"])
    write_bboxes(paths.bboxes, bboxes)
    summary = {
        "tool": "m3d2 synth",
        "version": __version__,
        "config": asdict(cfg),
        "houses": [r["summary"] for r in results],
    }
    write_text_atomic(Path(root) / "synth.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary
