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
  kind: ext_ode_grud
  hidden: 64
  dropout: 0.3
  solver:
    method: rk4
    steps: 1
    max_step: 1.0
    rtol: null
    atol: null
    max_steps: 10000
    min_step: 1.0e-10
    adjoint: false
  interval: gap
  time_scale: 1.0
  fused: true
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
  seed: 0
  fold: 2
  threads: 1
  max_batches_per_epoch: null
output:
  dir: checkpoints
  run_name: mortality_online-ext_ode_grud-fold2-seed0
