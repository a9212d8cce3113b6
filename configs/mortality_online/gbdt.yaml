# Gradient-boosted trees (LightGBM), online: features at every label hour (issue 36;
# src/models/gbdt/online_features.rs lists them), on mortality_online (docs/online.md); one row per label row.
# The parameters are configs/mortality/gbdt.yaml's (untuned, as the Python reference's).
# The optimizer section is unused by the trees (kept so every config has the same sections);
# training.fold, seed (bagging and feature sampling) and threads apply.
# Run: odegrud train --config configs/mortality_online/gbdt.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: mortality_online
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
  epochs: 40
  batch_size: 64
  eval_batch_size: 256
  patience: 10
  seed: 0
  fold: 0
  threads: 1
output:
  dir: checkpoints
