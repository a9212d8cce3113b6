# GRU-D trained on the residual of the gradient-boosted trees (issue 24's second hybrid):
# the trees trained on the fold first, then GRU-D (by this config's optimizer and training
# sections) with their logit of each record added to its own (out-of-fold logits on the
# training split, from boosters trained on the other inner_folds parts of it), so it learns
# what the trees miss; the stack predicts w_k * GRU-D logit + trees logit per task, with w_k
# fitted on the validation split (0: the trees alone).
# Run: odegrud train --config configs/multitask/residual_grud.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: multitask
  resolution_minutes: 60
  split_seed: 0
  # ICUType must not be an input: the cardiac and surgery labels derive from it.
  exclude_channels: [ICUType]
model:
  kind: stack
  mode: residual
  # The training split in this many parts for the out-of-fold tree logits.
  inner_folds: 5
  # The neural member: GRU-D as configs/multitask/grud.yaml, trained on the trees' residual.
  neural:
    kind: grud
    hidden: 64
    dropout: 0.3
  # The tree member: configs/multitask/gbdt.yaml's settings (all defaults).
  trees: {}
  # null: each task's weight of the GRU-D logit fitted on the validation split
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
