# GRU-D stacked with the gradient-boosted trees, online (issue 36): in-hospital death, at every hour 1..48
# (docs/online.md). Both members are trained on the fold as they are alone (GRU-D as
# configs/mortality_online/grud.yaml with the study's 60 epochs, the trees as configs/mortality_online/gbdt.yaml),
# and each task's logits are mixed with the weight fitted on the validation stays' label rows.
# Only mode mix predicts online (a residual member's offsets are per record).
# Run: odegrud train --config configs/mortality_online/stack_grud.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: mortality_online
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: stack
  mode: mix
  # The neural member: GRU-D exactly as configs/mortality_online/grud.yaml trains it.
  neural:
    kind: grud
    hidden: 64
    dropout: 0.3
  # The tree member: configs/mortality_online/gbdt.yaml's settings.
  trees:
    num_iterations: 1000
    early_stopping_rounds: 50
    learning_rate: 0.03
    num_leaves: 15
    max_depth: 4
    min_data_in_leaf: 20
    min_sum_hessian_in_leaf: 3.0
    feature_fraction: 0.6
    bagging_fraction: 0.8
    bagging_freq: 1
    lambda_l2: 0.0
  # null: the weight of the neural logit fitted on the validation label rows
  # (grid 0, 0.05, ..., 1); a number fixes it.
  neural_weight: null
optimizer:
  lr: 0.001
  weight_decay: 0.0
  grad_clip: 1.0
training:
  epochs: 60
  batch_size: 64
  eval_batch_size: 256
  patience: 10
  seed: 0
  fold: 0
  threads: 1
output:
  dir: checkpoints
