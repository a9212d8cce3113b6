# GRU-Simple: GRU on [forward-filled x; m; delta] (MODELS.md 2.2)
# on the synthetic dataset shipped in datasets/synthetic/ (400 stays, 2 tasks): a quick check
# that the model trains on a long-format dataset, in seconds.
# Run: odegrud train --config configs/synthetic/gru_simple.yaml
data:
  card: datasets/synthetic/synthetic.card.yaml   # the long-format dataset (docs/own_data.md)
  problem: card                                   # the card's labels: [death, long_stay]
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: gru_simple
  hidden: 64
  dropout: 0.3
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
