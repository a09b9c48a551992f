# CPU-sized detector for `make demo`: demo images (320x256) halved, 3 + 3 layers, D 128; about 0.4 s per step
# of 4 viewpoints on 2 cores, so 800 steps take about 6 minutes.
# Everything not listed keeps the paper's value (bsg/det/config.py): 11x11 BEV over [-5, 5] m, Z = 4 anchors
# in [-1, 2] m, focal 0.25 / 2 weight 2.0, L1 0.25, matcher costs 2.0 / 0.25, AdamW weight decay 0.01.
model:
  cnn_channels: [32, 64, 96, 128]
  embed_dim: 128
  num_heads: 8
  ffn_dim: 256
  dropout: 0.0
  encoder_layers: 3
  decoder_layers: 3
  num_queries: 50
  topk: 50
data:
  image_size: [128, 160]
  num_workers: 2
optim:
  lr: 5.0e-4        # the paper's 1e-4 is for 500 epochs on GPUs; a short CPU run needs more
  warmup_steps: 50
train:
  max_steps: 800
  batch_size: 4
  log_every: 20
  eval_every: 200
  ckpt_every: 100
