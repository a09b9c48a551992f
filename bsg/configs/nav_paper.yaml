# The paper's navigator finetuning (supplementary Training Details): every field at its default, which is the
# paper's value (bsg/navigator/config.py): hidden 768, 9 text / 2 panoramic / 4 BSG layers, batch 8, lr 1e-5,
# 25k iterations, |Omega^n| = 9, Gaussian N(0, diag(2)), W_f = 0.5, 0.7 / 0.3 branch weights.
model:
  max_text_len: 200  # the paper states none; DUET's scripts (R2R, REVERIE) read 200 tokens. The default 80 cuts
                     #   9 % of the benchmark world's R2R instructions and 60 % of R4R's (train-nav warns)
train:
  max_steps: 25000
