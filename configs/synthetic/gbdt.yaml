# Gradient-boosted trees (LightGBM) on summary features of the window (issue 24;
# src/models/gbdt/features.rs lists them): the tabular baseline, the synthetic dataset.
# The optimizer section is unused by the trees (kept so every config has the same sections);
# training.fold, seed (bagging and feature sampling) and threads apply.
# Run: odegrud train --config configs/synthetic/gbdt.yaml [--fold K] [--seed S]
data:
  card: datasets/synthetic/synthetic.card.yaml   # the long-format dataset (docs/own_data.md)
  problem: card                                   # the card's labels: [death, long_stay]
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: gbdt
  # LightGBM's own parameter names (passed to it unchanged); common untuned settings.
  num_iterations: 1000          # most trees per task; early stopping keeps the best
  early_stopping_rounds: 50     # rounds without a better validation AUROC
  learning_rate: 0.03
  num_leaves: 15                # a full tree of depth 4
  max_depth: 4
  min_data_in_leaf: 20
  min_sum_hessian_in_leaf: 3.0  # XGBoost's min_child_weight
  feature_fraction: 0.6         # XGBoost's colsample_bytree
  bagging_fraction: 0.8         # XGBoost's subsample
  bagging_freq: 1
  lambda_l2: 0.0
optimizer:
  lr: 0.001
  weight_decay: 0.0
  grad_clip: 1.0
training:
  epochs: 5
  batch_size: 32
  eval_batch_size: 256
  patience: 5
  seed: 0
  fold: 0
  threads: 1
output:
  dir: checkpoints
