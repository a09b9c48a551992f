# The paper's detector (supplementary "Training Details, 3D Detection"): static BEVFormer, 1280x1024 images,
# single-scale features, AdamW lr 1e-4 weight decay 0.01, 500 epochs (3463 train viewpoints / batch 8 = 433
# steps per epoch). The paper used precomputed ViT-B/16 features (768 channels): set model.backbone to
# precomputed or timm (model.timm_name, model.timm_pretrained) to follow it; the default CNN trains from scratch.
model:
  backbone: cnn
  embed_dim: 256
  num_heads: 8
  ffn_dim: 512
  encoder_layers: 6
  decoder_layers: 6
  num_queries: 100
  bev_h: 11
  bev_w: 11
  x_range: [-5.0, 5.0]
  y_range: [-5.0, 5.0]
  num_z: 4
  z_range: [-1.0, 2.0]
  decoder_attention: deformable  # BEVFormer's decoder: 4 bilinear samples per head around each reference point
  decoder_points: 4
loss:
  focal_alpha: 0.25
  focal_gamma: 2.0
  cls_weight: 2.0
  bbox_weight: 0.25
  match_cls_cost: 2.0
  match_bbox_cost: 0.25
  aux_loss: true
data:
  image_size: [1024, 1280]
  num_workers: 8
optim:
  lr: 1.0e-4
  weight_decay: 0.01
  warmup_steps: 500
train:
  max_steps: 216500
  batch_size: 8
  log_every: 50
  eval_every: 4330
  ckpt_every: 1000
