# GRU-Simple: GRU on inputs, mask and time since last observation (MODELS.md 2.2)
# on PhysioNet 2012 set-a, online: in-hospital death predicted at every hour 1..48 (docs/online.md).
# One pass per stay gives every hour's prediction; the loss is BCE over the label rows.
# Run: odegrud train --config configs/mortality_online/gru_simple.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: mortality_online
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: gru_simple
  hidden: 64
  dropout: 0.3
optimizer:
  lr: 0.001
  weight_decay: 0.0
  grad_clip: 1.0
training:
  epochs: 40
  batch_size: 64
  eval_batch_size: 256
  patience: 10
  seed: 0
  fold: 0
  threads: 1
output:
  dir: checkpoints
