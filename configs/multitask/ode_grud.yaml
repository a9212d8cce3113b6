# ODE-GRU-D (paper section 5.1; MODELS.md 2.3)
# on PhysioNet 2012 set-a, the four-task problem (death, stay < 3 days, cardiac, surgical).
# Run: odegrud train --config configs/multitask/ode_grud.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: multitask
  resolution_minutes: 60
  split_seed: 0
  # ICUType must not be an input: the cardiac and surgery labels derive from it.
  exclude_channels: [ICUType]
model:
  kind: ode_grud
  hidden: 64
  dropout: 0.3
  # The hidden-state solve per step; dopri5 needs rtol and atol, e.g.
  # solver: {method: dopri5, rtol: 1.0e-3, atol: 1.0e-4}
  solver: {method: rk4, steps: 1}
  # gap: integrate over the hours since the previous step / time_scale; unit: over [0, 1].
  interval: gap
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
