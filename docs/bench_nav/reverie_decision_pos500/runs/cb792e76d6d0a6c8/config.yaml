model: {hidden: 128, num_heads: 4, ffn_dim: 256, dropout: 0.0, text_layers: 2, pano_layers: 1,
  bsg_layers: 2, max_text_len: 80, vocab_size: 4000, vocab_file: '', angle_dim: 4,
  object_classes: false, pos_init_std: 0.02}
policy: {branch: pano, node_cells: 9, pooling: gaussian, gaussian_var: 2.0, gaussian_unit: m,
  bev_update: true, decision: both, fuse_weight: 0.5, bsg_weight: 0.7, fusion: fixed,
  max_actions: 15, return_to_best: true, progress_feature: true, stop_at_current: false}
loss: {tf_weight: 1.0, sf_weight: 1.0, og_weight: 1.0, branch_weight: 0.5}
data: {train_split: train, val_split: val_unseen, use_aug: true, val_episodes: 240}
optim: {lr: 0.0002, weight_decay: 0.0, warmup_steps: 50, min_lr_ratio: 1.0, grad_clip: 40.0}
train: {max_steps: 500, batch_size: 8, log_every: 10, eval_every: 100, ckpt_every: 100,
  seed: 1, device: auto, amp: false, max_minutes: 0.0, threads: 1, select_metric: auto}
