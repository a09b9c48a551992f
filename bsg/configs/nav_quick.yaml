# The navigator `make demo` trains: nav_demo (see it for every deviation from the paper and its reason) with one
# layer fewer in the text and grid / graph encoders and a higher learning rate, so that it learns to stop and to
# beat the forward baseline within the demo's minutes. On the demo world of seed 0 (R2R val_unseen, forward baseline
# 30.0 % SR; one thread beside another run) nav_demo reached 36.7 % SR in 12 minutes (233 steps, AMD EPYC family 26
# model 2); this config with lr 5e-4 26.7 % at step 200 and 35.0 % at 300, with lr 1e-3 42.9 % at step 200, then
# 33-40 % up to step 400 (AMD EPYC family 25 model 1, AVX2). The demo's figures for three seeds are in the README.
model:
  hidden: 128
  num_heads: 4
  ffn_dim: 256
  text_layers: 1       # nav_demo 2, paper 9
  pano_layers: 1
  bsg_layers: 1        # nav_demo 2, paper 4: the grid-level encoder is most of a step's FLOPs
  dropout: 0.0
policy:
  progress_feature: true
loss:
  tf_weight: 1.0
optim:
  lr: 1.0e-3           # nav_demo 2e-4
  warmup_steps: 50
train:
  max_steps: 300       # about 7 minutes of one thread here, validations included
  max_minutes: 8.0     # wall-clock cap: on a slower CPU the run stops early instead of running for hours
  batch_size: 8
  log_every: 10
  eval_every: 50
  ckpt_every: 50
  amp: false
  threads: 1           # two threads were slower than one for these small matrices (74 s against 57 s for 30 steps)
