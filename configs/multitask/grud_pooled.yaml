# GRU-D (Che et al. 2018; MODELS.md 2.1) whose head reads the whole window: the state at the
# last step beside the mean and the maximum of the states over the stay's steps (issue 24)
# on PhysioNet 2012 set-a, the four-task problem (death, stay < 3 days, cardiac, surgical).
# Run: odegrud train --config configs/multitask/grud_pooled.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: multitask
  resolution_minutes: 60
  split_seed: 0
  # ICUType must not be an input: the cardiac and surgery labels derive from it.
  exclude_channels: [ICUType]
model:
  kind: grud
  hidden: 64
  dropout: 0.3
  # fused: true     # one op with a hand-written backward (f32 CPU); false: the taped reference
  readout: pooled   # last (MODELS.md's GRU-D): the last state alone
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
  dir: checkpoints/pooled   # apart from grud's run folders, which have the same names
