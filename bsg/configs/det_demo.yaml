# CPU-sized detector for `make demo` on the 10-house procedural world (114 training viewpoints). Trains in about
# 10 minutes on 2 cores (about 0.55 s per step of 4 viewpoints, plus validation), so that the whole demo ends in
# 20-25 minutes; the README's longer runs set train.max_steps / max_minutes.
# Every deviation from the paper's values (bsg/det/config.py, det_paper.yaml) is listed with its reason; the
# measured effect of each is in the README (detector section, switches table). Everything not listed keeps the
# paper's value: 11x11 BEV over [-5, 5] m, Z = 4 anchors, BEVFormer's deformable decoder (model.decoder_attention;
# every run recorded before 2026-12-24 had the global one: add --set model.decoder_attention=global to repeat one),
# focal 0.25 / 2 weight 2.0, L1 weight 0.25, AdamW weight decay 0.01.
model:
  cnn_channels: [32, 64, 128]  # 3 stages, stride 8: 20x16 features per camera (stride 16 gives 10x8)
  embed_dim: 128
  num_heads: 8
  ffn_dim: 256
  dropout: 0.0
  encoder_layers: 3
  decoder_layers: 3
  z_range: [-1.5, 1.0]         # ego z of the anchors: floor (~-1.5 m) to ceiling (~+1 m); [-1, 2] misses the floor
  query_init: grid             # 2 queries per BEV cell (heights -1.0, 0.0) instead of random reference points
  grid_query_z: [-1.0, 0.0]
  query_content: bev           # a grid query starts from its cell's BEV feature
  yaw_code: sincos2            # (sin 2yaw, cos 2yaw): continuous across the canonical +-pi/2 cut
  perspective_aux: true        # dense image-view class / depth targets for the from-scratch CNN (training only)
  bev_aux: true                # dense centre-cell class / box targets on the BEV features (training only)
  topk: 50
loss:
  match_cls_cost: 1.0          # paper 2.0 / 0.25, chosen to keep assignments local to a query's cell; in a 600-step
  match_bbox_cost: 2.0         #   test the paper's costs did at least as well (README, detector switches table)
data:
  image_size: [128, 160]       # the demo's 320x256 images halved
  max_rotation: 180            # exact augmentation of the train split: turn the ego frame by U(-180, 180) degrees
  mirror_prob: 0.5             #   and mirror y -> -y with the images flipped
  num_workers: 1
optim:
  lr: 5.0e-4                   # the paper's 1e-4 is for 500 epochs on GPUs; a short CPU run needs more
  warmup_steps: 50
train:
  max_steps: 1000             # 2000 steps (20 minutes) reach 5.0 mAP@0.25 instead of the demo's ~2 (README)
  max_minutes: 10             # wall-clock cap: on a slower CPU the run stops early instead of running for hours
  batch_size: 4
  log_every: 20
  eval_every: 250
  ckpt_every: 250
  amp: auto                    # bfloat16 autocast on a GPU, float32 on every CPU (the same numbers on any CPU kind);
                               # fastest: also a CPU's native bfloat16 where a probe shows it faster (bsg.runtime.precision)
