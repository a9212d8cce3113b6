# ODE-RNN (Rubanova et al. 2019; MODELS.md 2.5)
# on PhysioNet 2012 set-a, online: KDIGO stage-1 AKI onset within 6 hours, predicted at every hour 1..48 (docs/online.md).
# One pass per stay; each hour's state is the last step's, evolved by the ODE to that hour.
# Run: odegrud train --config configs/aki_online/ode_rnn.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: aki_online
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: ode_rnn
  hidden: 64
  dropout: 0.3
  ode_units: 64
  # Fixed steps of at most max_step model time units, per patient (time_scale 48: one
  # unit is the 48 h window, so 0.25 = 12 h). The tanh-MLP right-hand side's rates
  # are of order 1 per unit at initialisation; 0.25 keeps rk4 (stable for rate * step
  # < 2.78) stable up to rates of 11 per unit, and costs one step for every gap of
  # the hourly grid below 12 h.
  solver: {method: rk4, max_step: 0.25}
  # Time in units of the 48-hour window, as in the Latent ODE code.
  time_scale: 48.0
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
