# The paper's pretraining (sec. 3.3 "Pretraining", supplementary "Pretraining Objectives" and "Training Details"):
# every field at its default, which is the paper's value (bsg/navigator/pretrain_config.py): LXMERT-sized navigator
# (hidden 768, 9 text / 2 panoramic / 4 BSG layers), MLM / MRC / SAP-PM (+ OG on REVERIE) sampled 1:1:1:1, one task
# per mini-batch, 15 % of the word tokens masked, 0.5 between L_SAP and L_SAP-PM, Adam lr 1e-4, batch 32,
# 100k iterations. Finetune with nav_paper (lr 1e-5, batch 8, 25k iterations): train-nav --init RUN/last.pt.
train:
  max_steps: 100000
  batch_size: 32
optim:
  lr: 1.0e-4
