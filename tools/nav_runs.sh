#!/usr/bin/env bash
# The README's navigator measurements on the demo world (after `make demo`): one train-nav run per call, then its
# val_unseen submission and metrics. Usage: tools/nav_runs.sh NAME DATASET BRANCH SEED MINUTES [extra --set ...]
# e.g. tools/nav_runs.sh r2r_full_s0 r2r full 0 15
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${VENV:-.venv}/bin
DEMO=${DEMO:-demo}
name=$1 dataset=$2 branch=$3 seed=$4 minutes=$5
shift 5
stores=(--bev "$DEMO/bev_store" --pano "$DEMO/pano_store")
[ "$dataset" = reverie ] && stores+=(--objects "$DEMO/object_store")
run="$DEMO/runs/$name"
mode=(--config nav_demo --set "policy.branch=$branch" --set "train.seed=$seed" --set "train.max_minutes=$minutes" \
    --set train.max_steps=100000 --set train.eval_every=100 --set train.ckpt_every=100 "$@")
[ -f "$run/last.pt" ] && mode=(--resume)
"$BIN/bsg" train-nav --dataset "$dataset" --data "$DEMO/world" "${stores[@]}" --out "$run" --no-progress "${mode[@]}"
"$BIN/bsg" navigate --ckpt "$run/best.pt" --data "$DEMO/world" --dataset "$dataset" --split val_unseen "${stores[@]}" \
    -o "$run/val_unseen.json"
"$BIN/bsg" eval-nav --dataset "$dataset" --split val_unseen --data "$DEMO/world" --preds "$run/val_unseen.json" \
    --out "$run/val_unseen_metrics.json"
