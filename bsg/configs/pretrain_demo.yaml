# CPU-sized pretraining for the procedural demo world: `bsg pretrain --config pretrain_demo`, then
# `bsg train-nav --config nav_demo --init RUN/last.pt`. The model and policy sections are nav_demo's (train-nav --init
# loads the navigator strictly, so the two must build the same network); every other deviation from the paper's
# pretraining values (bsg/navigator/pretrain_config.py, pretrain_paper.yaml) is listed with its reason. Kept at the
# paper's values: MLM / MRC / SAP-PM (/ OG) sampled 1:1:1:1, one task per batch, 15 % of the word tokens masked,
# 0.5 between L_SAP and L_SAP-PM, Adam 1e-4 after warm-up.
model:
  hidden: 128          # nav_demo's (paper 768)
  num_heads: 4
  ffn_dim: 256
  text_layers: 2       # nav_demo's (paper 9)
  pano_layers: 1       # nav_demo's (paper 2)
  bsg_layers: 2        # nav_demo's (paper 4)
  dropout: 0.0         # nav_demo's (paper 0.1)
policy:
  progress_feature: true  # nav_demo's (not in the paper)
optim:
  lr: 1.0e-4           # the paper's pretraining rate
  warmup_steps: 50
train:
  max_steps: 2000      # paper 100k; a CPU run stops at max_minutes first (see below)
  max_minutes: 10.0    # wall-clock cap of the demo pretraining
  batch_size: 16       # paper 32: half, to get more updates per CPU minute (measured step time: README / report)
  log_every: 20
  eval_every: 200
  ckpt_every: 200
  amp: false           # float32: small matrices gain nothing from bfloat16 on a CPU
  threads: 1           # one thread per run: small matrices, two runs side by side on 2 cores
data:
  val_episodes: 64     # validate the tasks on the first 64 val_unseen instructions (fixed draws)
