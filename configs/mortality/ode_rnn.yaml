# ODE-RNN (Rubanova et al. 2019; MODELS.md 2.5)
# on PhysioNet 2012 set-a, in-hospital mortality.
# Run: odegrud train --config configs/mortality/ode_rnn.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: mortality
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: ode_rnn
  hidden: 64
  dropout: 0.3
  ode_units: 64
  solver: {method: rk4, steps: 1}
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
