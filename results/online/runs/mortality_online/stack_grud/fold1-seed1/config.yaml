data:
  dir: null
  set: a
  cache: null
  problem: mortality_online
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
  lenient: false
model:
  kind: stack
  neural:
    kind: grud
    hidden: 64
    dropout: 0.3
    fused: true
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
  neural_weight: null
optimizer:
  lr: 0.001
  weight_decay: 0.0
  beta1: 0.9
  beta2: 0.999
  eps: 1.0e-8
  grad_clip: 1.0
training:
  epochs: 60
  batch_size: 64
  eval_batch_size: 256
  patience: 10
  seed: 1
  fold: 1
  threads: 2
  max_batches_per_epoch: null
output:
  dir: checkpoints
  run_name: mortality_online-stack_grud-fold1-seed1
