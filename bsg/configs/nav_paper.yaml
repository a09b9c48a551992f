# The paper's navigator finetuning (supplementary Training Details): every field at its default, which is the
# paper's value (bsg/navigator/config.py): hidden 768, 9 text / 2 panoramic / 4 BSG layers, batch 8, lr 1e-5,
# 25k iterations, |Omega^n| = 9, Gaussian N(0, diag(2)), W_f = 0.5, 0.7 / 0.3 branch weights.
train:
  max_steps: 25000
