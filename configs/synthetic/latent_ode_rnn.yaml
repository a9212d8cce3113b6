# Latent ODE with an RNN encoder (Rubanova et al. 2019; MODELS.md 2.6)
# on the synthetic dataset shipped in datasets/synthetic/ (400 stays, 2 tasks): a quick check
# that the model trains on a long-format dataset, in seconds.
# Run: odegrud train --config configs/synthetic/latent_ode_rnn.yaml
data:
  card: datasets/synthetic/synthetic.card.yaml   # the long-format dataset (docs/own_data.md)
  problem: card                                   # the card's labels: [death, long_stay]
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: latent_ode
  hidden: 64
  dropout: 0.0
  encoder: rnn
  poisson: false
  latent_dim: 20
  ode_units: 64
  # Fixed steps of at most max_step model time units, per patient (time_scale 48: one
  # unit is the 48 h window, so 0.25 = 12 h). The tanh-MLP right-hand side's rates
  # are of order 1 per unit at initialisation; 0.25 keeps rk4 (stable for rate * step
  # < 2.78) stable up to rates of 11 per unit, and costs one step for every gap of
  # the hourly grid below 12 h.
  solver: {method: rk4, max_step: 0.25}
  time_scale: 48.0
  obs_std: 0.5
  ce_weight: 100.0
  kl_warmup_epochs: 2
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
