# Control: ODE-GRU-D with unit-length solves by one Euler step (interval: unit, euler, max_step 1),
# which is GRU-D's update by construction (docs/deviations.md, "ODE-GRU-D's sign"). Trained like GRU-D it must land
# within noise of GRU-D; if not, the pipeline differs between models (issue 11, scripts/study.sh).
# on PhysioNet 2012 set-a, in-hospital mortality.
# Run: odegrud train --config configs/mortality/ablations/ode_grud_control.yaml [--fold K] [--seed S]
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
  # Fixed steps of at most max_step model time units (hours here, time_scale 1), per
  # patient: a gap of d hours takes ceil(d / max_step) steps. Why 1 h: the cell's
  # velocity z (h_tilde - h) has rate z < 1, and a step h keeps |R(-z h)| < 1 (and h
  # inside [-1, 1], as the exact flow does) for euler while z h <= 1, for midpoint and
  # rk4 while z h < 2 and 2.78; one rk4 step across a 10 h gap amplifies instead
  # (tests/ode_step_policy.rs checks every method on gaps up to 48 h).
  solver: {method: euler, max_step: 1.0}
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
