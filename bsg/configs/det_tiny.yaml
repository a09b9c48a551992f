# Test-sized detector: seconds per run on one CPU core (tests, benchmarks of the plumbing).
model:
  cnn_channels: [16, 32, 32]
  embed_dim: 32
  num_heads: 4
  ffn_dim: 64
  dropout: 0.0
  encoder_layers: 1
  decoder_layers: 2
  num_queries: 12
  topk: 12
data:
  image_size: [48, 64]
  num_workers: 0
optim:
  lr: 2.0e-3
  warmup_steps: 5
train:
  max_steps: 10
  batch_size: 2
  log_every: 1
  eval_every: 5
  ckpt_every: 5
