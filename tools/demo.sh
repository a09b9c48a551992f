#!/usr/bin/env bash
# The main job on the built-in procedural world, end to end (called by `make demo`):
#   synth -> build -> validate / stats / show -> eval (oracle, jittered) -> train the BEV detector -> predict ->
#   eval (detector vs the no-image prior) -> BEV feature store -> R4R -> navigation baselines -> eval-nav ->
#   panoramic / object stores -> BSG navigator (train-nav on R2R, navigate, eval-nav, show-nav).
# Environment: DEMO (output folder), HOUSES, SEED, SIZE (WxH), VENV; DET_CONFIG (default det_demo) and DET_ARGS
# (extra train-det arguments, e.g. "--set train.max_steps=20") for a quick run; NAV_CONFIG (default nav_quick) and
# NAV_ARGS alike for train-nav; AUG (default 120): extra train-only R2R paths per train house (m3d2 synth --aug-paths).
# PRESET=benchmark runs the same steps on the benchmark world (m3d2 synth --preset benchmark: HOUSES 60, SIZE
# 160x128, AUG 0 unless given); DET_FROM=RUN reuses the detector of an earlier run folder (RUN/best.pt) instead of
# training one (e.g. the demo's on the benchmark world: DEMO=demo_bench PRESET=benchmark DET_FROM=demo/det).
# A rerun after an interruption continues: complete steps are skipped (markers in $DEMO/.steps, see
# tools/demo_steps.py) and an interrupted detector or navigator run is resumed from its last.pt with --resume.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PRESET=${PRESET:-demo}
if [ "$PRESET" = benchmark ]; then
    HOUSES=${HOUSES:-60} SIZE=${SIZE:-160x128} AUG=${AUG:-0}
fi
DET_FROM=${DET_FROM:-}
DEMO=${DEMO:-demo}
HOUSES=${HOUSES:-10}
SEED=${SEED:-0}
SIZE=${SIZE:-320x256}
DET_CONFIG=${DET_CONFIG:-det_demo}
DET_ARGS=${DET_ARGS:-}
NAV_CONFIG=${NAV_CONFIG:-nav_quick}
NAV_ARGS=${NAV_ARGS:-}
AUG=${AUG:-120}
BIN="$VENV/bin"
STEPS=("$BIN/python" tools/demo_steps.py)
say() { printf '\n==> %s\n' "$*"; }
START=$(date +%s)
TIMES=()

key="houses=$HOUSES seed=$SEED size=$SIZE det=$DET_CONFIG $DET_ARGS"
[ "$PRESET" != demo ] && key="preset=$PRESET aug=$AUG $key"
[ -n "$DET_FROM" ] && key="$key det_from=$DET_FROM"
"${STEPS[@]}" check "$DEMO" "$key"
# run_step NAME TITLE: run step_NAME unless a previous run completed it
run_step() {
    if "${STEPS[@]}" done "$DEMO" "$1"; then
        say "$2: complete, skipped (make clean to start over)"
        return
    fi
    say "$2"
    local t0
    t0=$(date +%s)
    "step_$1"
    "${STEPS[@]}" mark "$DEMO" "$1"
    TIMES+=("$(printf '%-11s %5.1f min' "$1" "$(awk "BEGIN {print ($(date +%s) - $t0) / 60}")")")
}

step_world() {
    "$BIN/m3d2" synth --out "$DEMO/world" --preset "$PRESET" --houses "$HOUSES" --seed "$SEED" --image-size "$SIZE" \
        --aug-paths "$AUG"
    "$BIN/m3d2" check "$DEMO/world" --quiet
}

step_build() {  # m3d2 build resumes by itself and prints the statistics table
    "$BIN/m3d2" build --scans "$DEMO/world/v1/scans" --out "$DEMO/m3d2"
    "$BIN/m3d2" validate "$DEMO/m3d2"
}

# the viewpoint the pictures show: the first val_unseen viewpoint with at least 3 boxes
pick_viewpoint() {
    read -r scan vp < <("$BIN/python" -c "from m3d2.shards import ShardReader; r = ShardReader('$DEMO/m3d2'); print(*(r.keys('val_unseen', min_boxes=3) or r.keys())[0])")
    echo "pictures of scan $scan, viewpoint $vp"
}

step_show() {
    "$BIN/m3d2" show "$DEMO/m3d2" --scan "$scan" --viewpoint "$vp" -o "$DEMO/show_${scan}.png"
    "$BIN/m3d2" export "$DEMO/m3d2" --format mmdet3d -o "$DEMO/mmdet3d_infos.pkl"
    "$BIN/m3d2" export "$DEMO/m3d2" --format mmdet3d-legacy --box-convention mmdet3d-v0 -o "$DEMO/bevformer_infos.pkl"
}

step_eval_gt() {
    "$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --oracle --out "$DEMO/eval_oracle" --no-plots
    "$BIN/python" tools/jitter_predictions.py --gt "$DEMO/m3d2" --split val_unseen --out "$DEMO/jitter.parquet" \
        --center-sigma 0.1 --size-sigma 0.1 --yaw-sigma 0.1 --drop 0.1 --false-positives 0.2 --seed 0
    "$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --pred "$DEMO/jitter.parquet" --out "$DEMO/eval_jitter"
}

step_det() {
    if [ -n "$DET_FROM" ]; then
        echo "reusing the detector $DET_FROM/best.pt (DET_FROM)"
        mkdir -p "$DEMO/det"
        cp "$DET_FROM/best.pt" "$DEMO/det/best.pt"
        return
    fi
    # shellcheck disable=SC2086  # DET_ARGS is a list of arguments
    case "$("${STEPS[@]}" train-mode "$DEMO" det "$DEMO/det")" in
        resume)
            echo "continuing the interrupted detector run in $DEMO/det (bsg train-det --resume)"
            "$BIN/bsg" train-det --shards "$DEMO/m3d2" --out "$DEMO/det" --resume ;;
        *)
            "$BIN/bsg" train-det --shards "$DEMO/m3d2" --config "$DET_CONFIG" --out "$DEMO/det" $DET_ARGS ;;
    esac
}

step_det_eval() {
    "$BIN/bsg" predict --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" --split val_unseen -o "$DEMO/det_val.parquet"
    "$BIN/bsg" predict --prior --shards "$DEMO/m3d2" --split val_unseen -o "$DEMO/prior_val.parquet"
    "$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --pred "$DEMO/prior_val.parquet" --out "$DEMO/eval_prior"
    "$BIN/m3d2" eval --gt "$DEMO/m3d2" --split val_unseen --pred "$DEMO/det_val.parquet" --out "$DEMO/eval_det"
    "$BIN/bsg" show-det --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" --scan "$scan" --viewpoint "$vp" \
        -o "$DEMO/det_${scan}.png"
    "$BIN/bsg" extract-bev --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" -o "$DEMO/bev_store"
}

step_nav() {
    "$BIN/bsg" make-r4r --data "$DEMO/world"
    for dataset in r2r reverie r4r; do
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
}

step_nav_stores() {
    "$BIN/bsg" extract-pano --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" -o "$DEMO/pano_store"
    "$BIN/bsg" extract-objects --ckpt "$DEMO/det/best.pt" --shards "$DEMO/m3d2" -o "$DEMO/object_store"
}

STORES=(--bev "$DEMO/bev_store" --pano "$DEMO/pano_store")
step_navigator() {
    # shellcheck disable=SC2086  # NAV_ARGS is a list of arguments
    case "$("${STEPS[@]}" train-mode "$DEMO" navigator "$DEMO/nav_r2r")" in
        resume)
            echo "continuing the interrupted navigator run in $DEMO/nav_r2r (bsg train-nav --resume)"
            "$BIN/bsg" train-nav --dataset r2r --data "$DEMO/world" "${STORES[@]}" --out "$DEMO/nav_r2r" --resume ;;
        *)
            "$BIN/bsg" train-nav --dataset r2r --data "$DEMO/world" "${STORES[@]}" --config "$NAV_CONFIG" \
                --out "$DEMO/nav_r2r" $NAV_ARGS ;;
    esac
    "$BIN/bsg" navigate --ckpt "$DEMO/nav_r2r/best.pt" --data "$DEMO/world" --dataset r2r --split val_unseen \
        "${STORES[@]}" -o "$DEMO/nav/r2r_bsg.json"
    "$BIN/bsg" eval-nav --dataset r2r --split val_unseen --data "$DEMO/world" --preds "$DEMO/nav/r2r_bsg.json" \
        --out "$DEMO/nav/r2r_bsg_metrics.json"
    first=$("$BIN/python" -c "import json; print(json.load(open('$DEMO/nav/r2r_bsg.json'))[0]['instr_id'])")
    "$BIN/bsg" show-nav --ckpt "$DEMO/nav_r2r/best.pt" --data "$DEMO/world" --dataset r2r --split val_unseen \
        "${STORES[@]}" --instr-id "$first" --steps 1,2,3 -o "$DEMO/nav/show_nav"
}

run_step world "1. procedural world: $HOUSES houses, seed $SEED, $SIZE images -> $DEMO/world"
run_step build "2. Matterport3D^2 build -> $DEMO/m3d2 (statistics beside the paper's)"
pick_viewpoint
run_step show "   picture of one viewpoint, mmdetection3d export"
run_step eval_gt "3. detection evaluation: oracle and jittered ground truth"
run_step det "4. BEV detector: train ($DET_CONFIG on the CPU, about 10 minutes)"
run_step det_eval "   predict, evaluate against the no-image prior, BEV feature store"
run_step nav "5. navigation: R4R, baselines (R2R, REVERIE, R4R), official metrics"
run_step nav_stores "6. panoramic and object feature stores of the detector's backbone"
run_step navigator "7. BSG navigator on R2R: train ($NAV_CONFIG: 300 steps, about 8 minutes), navigate, eval-nav, show-nav"

say "done: outputs in $DEMO/, $(awk "BEGIN {printf \"%.1f\", ($(date +%s) - $START) / 60}") minutes in this run"
[ ${#TIMES[@]} -gt 0 ] && printf '    %s\n' "${TIMES[@]}"
"$BIN/python" tools/demo_summary.py "$DEMO"
exit 0
