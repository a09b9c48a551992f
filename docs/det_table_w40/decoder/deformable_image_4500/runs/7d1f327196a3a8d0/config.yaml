model:
  backbone: cnn
  cnn_channels: [32, 64, 128]
  timm_name: vit_base_patch16_224
  timm_pretrained: false
  feature_channels: 768
  embed_dim: 128
  num_heads: 8
  ffn_dim: 256
  dropout: 0.0
  bev_h: 11
  bev_w: 11
  x_range: [-5.0, 5.0]
  y_range: [-5.0, 5.0]
  num_z: 4
  z_range: [-1.5, 1.0]
  num_offsets: 2
  depth_eps: 1.0e-05
  view_transformer: bevformer
  depth_range: [1.0, 10.0]
  depth_step: 0.5
  encoder_layers: 3
  decoder_layers: 3
  num_queries: 100
  query_init: grid
  grid_query_z: [-1.0, 0.0]
  query_content: bev
  decoder_attention: deformable
  decoder_points: 4
  decoder_image_attention: true
  num_classes: 17
  box_z_range: [-2.0, 2.5]
  box_mode: obb
  yaw_code: sincos2
  topk: 50
  perspective_aux: true
  bev_aux: true
  dense_depth_aux: false
loss: {focal_alpha: 0.25, focal_gamma: 2.0, cls_weight: 2.0, bbox_weight: 0.25, match_cls_cost: 1.0,
  match_bbox_cost: 2.0, aux_loss: true, persp_cls_weight: 1.0, persp_depth_weight: 0.25,
  bev_cls_weight: 1.0, bev_box_weight: 0.25, depth_weight: 3.0}
data:
  image_size: [128, 160]
  train_split: train
  val_split: val_unseen
  filter_to_range: true
  max_rotation: 180.0
  mirror_prob: 0.5
  num_workers: 1
optim:
  lr: 0.0005
  weight_decay: 0.01
  betas: [0.9, 0.999]
  backbone_lr_mult: 1.0
  warmup_steps: 50
  min_lr_ratio: 0.001
  grad_clip: 35.0
train: {max_steps: 4500, batch_size: 4, log_every: 20, eval_every: 750, ckpt_every: 250,
  seed: 2, device: auto, amp: false, max_minutes: 0.0, select_metric: mAP@0.25}
