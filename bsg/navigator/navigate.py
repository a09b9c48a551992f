"""``bsg navigate``: run a trained navigator on a split and write the official submission (``predObjId`` on REVERIE).

bsg navigate --ckpt RUN/best.pt --data WORLD --dataset r2r --split val_unseen --bev BEV --pano PANO -o sub.json
bsg eval-nav --data WORLD --dataset r2r --split val_unseen --preds sub.json
bsg navigate ... --set policy.bsg_weight=1.0 -o bsg_only.json   # the same weights, decided by the BSG branch alone
bsg navigate ... --instructions shuffled -o blind.json          # another path's instructions: does it read them?
bsg navigate ... --record episodes/ -o sub.json                 # and one Foxglove MCAP per episode (see record.py)

``--set`` changes the decision rule of a trained model: only the fields of :data:`INFERENCE_FIELDS`, which weigh,
pool or fall back on the scores the weights produce (no parameter depends on them).
"""

from __future__ import annotations

import argparse

import torch

from bsg.nav.data import INSTRUCTION_MODES, add_task_arguments, get_spec, load_episodes, shuffle_instructions
from bsg.nav.submission import write_submission
from bsg.nav.world import NavWorld
from bsg.navigator.config import NavConfig
from bsg.navigator.engine import build_agent, check_stores, load_navigator, run_policy, warn_long_instructions
from bsg.navigator.record import record_rollouts
from bsg.navigator.stores import add_store_arguments, match_checkpoint, open_stores
from bsg.runtime.config import apply_overrides
from bsg.runtime.distributed import add_device_argument, resolve_device
from m3d2.errors import InputError

INFERENCE_FIELDS = (
    "policy.bsg_weight",
    "policy.fuse_weight",
    "policy.decision",
    "policy.pooling",
    "policy.gaussian_var",
    "policy.gaussian_unit",
    "policy.return_to_best",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ckpt", required=True, help="checkpoint written by 'bsg train-nav'")
    add_task_arguments(parser)
    add_store_arguments(parser)
    parser.add_argument("-o", "--out", required=True, help="submission JSON to write")
    parser.add_argument("--record", metavar="DIR", help="also write DIR/<instr_id>.mcap per episode: the map, pose, "
                        "cameras, BEV scores and decisions of every step, to replay in Foxglove (the submission is "
                        "the same; layout: bsg/navigator/foxglove_layout.json)")
    parser.add_argument("--batch-size", type=int, default=16, help="episodes rolled out together (default 16)")
    add_device_argument(parser)
    parser.add_argument(
        "--instructions",
        default="given",
        choices=INSTRUCTION_MODES,
        help="given (default), or shuffled: every episode reads the instructions of another path of its scan (the "
        "vision-only probe; eval-nav still scores the episode's own path)",
    )
    parser.add_argument("--shuffle-seed", type=int, default=0, help="seed of --instructions shuffled (default 0)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="policy.KEY=VALUE",
        help=f"change the trained model's decision rule (repeatable): {', '.join(INFERENCE_FIELDS)}",
    )


def decision_overrides(cfg: NavConfig, overrides) -> NavConfig:
    """``cfg`` with ``section.key=value`` items applied, each one of :data:`INFERENCE_FIELDS`."""
    for item in overrides:
        key = item.partition("=")[0].strip()
        if key not in INFERENCE_FIELDS:
            raise InputError(
                f"--set {item}: {key} cannot change after training (choose from {', '.join(INFERENCE_FIELDS)})"
            )
        if cfg.policy.fusion == "learned" and key in ("policy.bsg_weight", "policy.fuse_weight"):
            raise InputError(f"--set {item}: the checkpoint learned its fusion weights (policy.fusion=learned)")
    return apply_overrides(cfg, overrides)


def navigate(
    ckpt: str,
    data,
    dataset: str,
    split: str,
    stores,
    batch_size: int = 16,
    device="cpu",
    overrides=(),
    echo=None,
    instructions: str = "given",
    shuffle_seed: int = 0,
    record=None,
) -> list[dict]:
    """Greedy rollouts of ``split`` by the checkpoint (its decision rule changed by ``overrides``); ``echo`` gets
    the warning when instructions are longer than the model reads. ``instructions="shuffled"``: each episode reads
    another path's instructions (:func:`~bsg.nav.data.shuffle_instructions`, seed ``shuffle_seed``), under its own
    instruction id, so that ``eval-nav`` scores it against its own path. ``record``: a folder, where each episode's
    recording goes (:func:`~bsg.navigator.record.record_rollouts`: the same entries)."""
    if instructions not in INSTRUCTION_MODES:
        raise InputError(f"instructions={instructions!r}: expected one of {', '.join(INSTRUCTION_MODES)}")
    model, cfg, tokenizer, meta = load_navigator(ckpt, device)
    if overrides:
        cfg = decision_overrides(cfg, overrides)
        model.cfg = cfg  # the model reads the branch and fusion weights from its config at every step
    if cfg.train.threads:  # the run's thread count: small matrices, and no oversubscription beside other runs
        torch.set_num_threads(cfg.train.threads)
    if meta["dataset"] != dataset:
        raise InputError(f"--ckpt {ckpt}: trained on {meta['dataset']}, not {dataset}")
    check_stores(cfg, dataset, stores)
    match_checkpoint(stores, meta, f"--ckpt {ckpt}", ckpt)
    world = NavWorld(data)
    episodes = load_episodes(world, dataset, split)
    if instructions == "shuffled":
        episodes = shuffle_instructions(episodes, shuffle_seed)
    if echo is not None:
        warn_long_instructions(tokenizer, cfg, {split: episodes}, echo)
    agent = build_agent(model, cfg, world, dataset, tokenizer, stores, device)
    object_goal = get_spec(dataset).object_goal
    if object_goal and stores.objects is None and echo is not None:
        echo("REVERIE without an object store (--objects): navigation only, predObjId -1 (RGS and RGSPL 0)")
    if record is not None:
        return record_rollouts(agent, episodes, batch_size, object_goal, record, echo)
    return run_policy(agent, episodes, batch_size, object_goal)


def run(args: argparse.Namespace) -> int:
    if args.batch_size < 1:
        raise InputError("--batch-size must be >= 1")
    device = resolve_device(args.device)
    stores = open_stores(args.bev, args.pano, args.objects)
    entries = navigate(
        args.ckpt,
        args.data,
        args.dataset,
        args.split,
        stores,
        args.batch_size,
        device,
        args.set,
        echo=print,
        instructions=args.instructions,
        shuffle_seed=args.shuffle_seed,
        record=args.record,
    )
    write_submission(args.out, entries)
    note = f" (instructions shuffled, seed {args.shuffle_seed})" if args.instructions == "shuffled" else ""
    print(f"navigator on {args.dataset} {args.split}{note}: {len(entries)} trajectories -> {args.out}")
    return 0
