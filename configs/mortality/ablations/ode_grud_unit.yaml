# Ablation: ODE-GRU-D with unit-length hidden-state solves (interval: unit) instead of gap-length ones.
# on PhysioNet 2012 set-a, in-hospital mortality.
# Run: odegrud train --config configs/mortality/ode_grud.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: mortality
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: ode_grud
  hidden: 64
  dropout: 0.3
  # The hidden-state solve per step; dopri5 needs rtol and atol, e.g.
  # solver: {method: dopri5, rtol: 1.0e-3, atol: 1.0e-4}
  solver: {method: rk4, steps: 1}
  # gap: integrate over the hours since the previous step / time_scale; unit: over [0, 1].
  interval: unit
  time_scale: 1.0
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
