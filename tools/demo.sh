#!/usr/bin/env bash
# The main job on the built-in procedural world, end to end (called by `make demo`):
#   synth -> build -> validate / stats / show -> eval (oracle, jittered) -> train the BEV detector -> predict ->
#   eval (detector vs the no-image prior) -> BEV feature store -> R4R -> navigation baselines -> eval-nav.
# Environment: DEMO (output folder), HOUSES, SEED, SIZE (WxH), VENV.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
DEMO=${DEMO:-demo}
HOUSES=${HOUSES:-10}
SEED=${SEED:-0}
SIZE=${SIZE:-320x256}
BIN="$VENV/bin"
step() { printf '\n==> %s\n' "$*"; }

step "1. procedural world: $HOUSES houses, seed $SEED, $SIZE images -> $DEMO/world"
"$BIN/m3d2" synth --out "$DEMO/world" --houses "$HOUSES" --seed "$SEED" --image-size "$SIZE"
"$BIN/m3d2" check "$DEMO/world" --quiet

step "2. Matterport3D^2 build -> $DEMO/m3d2"
"$BIN/m3d2" build --scans "$DEMO/world/v1/scans" --out "$DEMO/m3d2"
"$BIN/m3d2" validate "$DEMO/m3d2"
"$BIN/m3d2" stats "$DEMO/m3d2"
read -r scan vp < <("$BIN/python" -c "from m3d2.shards import ShardReader; print(*ShardReader('$DEMO/m3d2').keys('val_unseen', min_boxes=3)[0])")
"$BIN/m3d2" show "$DEMO/m3d2" --scan "$scan" --viewpoint "$vp" -o "$DEMO/show_${scan}.png"
"$BIN/m3d2" export "$DEMO/m3d2" --format mmdet3d -o "$DEMO/mmdet3d_infos.pkl"
"$BIN/m3d2" export "$DEMO/m3d2" --format mmdet3d-legacy --box-convention mmdet3d-v0 -o "$DEMO/bevformer_infos.pkl"

step "3. detection evaluation: oracle and jittered ground truth"
"$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --oracle --out "$DEMO/eval_oracle" --no-plots
"$BIN/python" tools/jitter_predictions.py --gt "$DEMO/m3d2" --split val_unseen --out "$DEMO/jitter.parquet" \
    --center-sigma 0.1 --size-sigma 0.1 --yaw-sigma 0.1 --drop 0.1 --false-positives 0.2 --seed 0
"$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --pred "$DEMO/jitter.parquet" --out "$DEMO/eval_jitter"

step "4. BEV detector: train (CPU, about 17 minutes), predict, evaluate against the no-image prior"
"$BIN/bsg" train-det --shards "$DEMO/m3d2" --config det_demo --out "$DEMO/det"
"$BIN/bsg" predict --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" --split val_unseen -o "$DEMO/det_val.parquet"
"$BIN/bsg" predict --prior --shards "$DEMO/m3d2" --split val_unseen -o "$DEMO/prior_val.parquet"
"$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --pred "$DEMO/prior_val.parquet" --out "$DEMO/eval_prior"
"$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --pred "$DEMO/det_val.parquet" --out "$DEMO/eval_det"
"$BIN/bsg" show-det --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" --scan "$scan" --viewpoint "$vp" \
    -o "$DEMO/det_${scan}.png"
"$BIN/bsg" extract-bev --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" -o "$DEMO/bev_store"

step "5. navigation: R4R, baselines, official metrics"
"$BIN/bsg" make-r4r --data "$DEMO/world"
for dataset in r2r reverie; do
    for agent in stop random forward shortest; do
        "$BIN/bsg" baseline --agent "$agent" --dataset "$dataset" --split val_unseen --data "$DEMO/world" \
            -o "$DEMO/nav/${dataset}_${agent}.json"
        "$BIN/bsg" eval-nav --dataset "$dataset" --split val_unseen --data "$DEMO/world" \
            --preds "$DEMO/nav/${dataset}_${agent}.json" --out "$DEMO/nav/${dataset}_${agent}_metrics.json"
    done
done
first=$("$BIN/python" -c "import json; print(json.load(open('$DEMO/nav/r2r_shortest.json'))[0]['instr_id'])")
"$BIN/bsg" show-episode --data "$DEMO/world" --dataset r2r --split val_unseen --instr-id "$first" \
    --preds "$DEMO/nav/r2r_random.json" -o "$DEMO/nav/episode_${first}.png"

step "done: outputs in $DEMO/"
