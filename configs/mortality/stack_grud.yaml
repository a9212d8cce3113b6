# GRU-D stacked with the gradient-boosted trees (issue 24's hybrid): both members
# trained on the fold as they are alone (GRU-D by this config's optimizer and training
# sections), their logits mixed per task with the weight fitted on the validation split.
# Run: odegrud train --config configs/mortality/stack_grud.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: mortality
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: stack
  # The neural member: GRU-D exactly as configs/mortality/grud.yaml trains it.
  neural:
    kind: grud
    hidden: 64
    dropout: 0.3
  # The tree member: configs/mortality/gbdt.yaml's settings (all defaults).
  trees: {}
  # null: each task's weight of the neural logit fitted on the validation split
  # (grid 0, 0.05, ..., 1); a number fixes it.
  neural_weight: null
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
