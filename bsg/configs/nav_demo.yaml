# CPU-sized navigator for `make demo` and the README's measurements on the procedural world. Every deviation from
# the paper's values (bsg/navigator/config.py, nav_paper.yaml) is listed with its reason; everything else keeps the
# paper's value: |Omega^n| = 9, Gaussian pooling N(0, diag(2)) in metres, BEV update on, graph + grid decisions,
# W_f = 0.5, branches 0.7 BSG / 0.3 panoramic, 15 actions, L = alpha L_TF + L_SF (+ L_OG), Adam.
model:
  hidden: 128          # paper 768 (LXMERT): a from-scratch CPU run cannot train 100M+ parameters in minutes
  num_heads: 4
  ffn_dim: 256
  text_layers: 2       # paper 9 (LXMERT-initialised); the procedural instructions use a vocabulary of ~70 words
  pano_layers: 1       # paper 2
  bsg_layers: 2        # paper 4
  dropout: 0.0         # paper 0.1: random masks cost 29 % of a CPU step (attention probabilities); short runs do not overfit
policy:
  progress_feature: true  # not in the paper: t / 15 on every stop token; the agent knows how many actions it took
loss:
  tf_weight: 1.0       # paper 0.2 after pretraining (which already teaches single-step actions on expert paths); from
                       #   scratch with 0.2 the agent never learnt to stop in 15 minutes (val_unseen TL 55 m, SR 16 %),
                       #   with 1.0 it stops (TL 27 m, SR 35 % after 200 steps): tools/nav_runs.sh, README
optim:
  lr: 2.0e-4           # paper 1e-5 is for finetuning a pretrained model; from scratch needs more
  warmup_steps: 50
train:
  max_steps: 100       # paper 25k after pretraining; about 5 minutes here (2.7 s per step of 8 episodes, TF + SF),
                       #   so the demo's result is reproduced exactly by a second run; README runs set max_minutes
  max_minutes: 6.0     # wall-clock cap: on a slower CPU the run stops early instead of running for hours
  batch_size: 8        # the paper's finetuning batch
  log_every: 10
  eval_every: 50
  ckpt_every: 50
  amp: false           # float32: the navigator's small matrices gain nothing from bfloat16 on a CPU
  threads: 1           # one thread per run: small matrices, two runs side by side on 2 cores
