# ODE-GRU-D (paper section 5.1; MODELS.md 2.3)
# on PhysioNet 2012 set-a, online: KDIGO stage-1 AKI onset within 6 hours, predicted at every hour 1..48 (docs/online.md).
# One pass per stay gives every hour's prediction; the loss is BCE over the label rows.
# Run: odegrud train --config configs/aki_online/ode_grud.yaml [--fold K] [--seed S]
data:
  # dir: /path/to/physionet2012   # else --data-dir, else $PHYSIONET_DIR
  set: a
  problem: aki_online
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: ode_grud
  hidden: 64
  dropout: 0.3
  # The hidden-state solve per step; dopri5 needs rtol and atol, e.g.
  # solver: {method: dopri5, rtol: 1.0e-3, atol: 1.0e-4}
  # Fixed steps of at most max_step model time units (hours here, time_scale 1), per
  # patient: a gap of d hours takes ceil(d / max_step) steps. Why 1 h: the cell's
  # velocity z (h_tilde - h) has rate z < 1, and a step h keeps |R(-z h)| < 1 (and h
  # inside [-1, 1], as the exact flow does) for euler while z h <= 1, for midpoint and
  # rk4 while z h < 2 and 2.78; one rk4 step across a 10 h gap amplifies instead
  # (tests/ode_step_policy.rs checks every method on gaps up to 48 h).
  solver: {method: rk4, max_step: 1.0}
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
