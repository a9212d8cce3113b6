# GRU-D (Che et al. 2018; MODELS.md 2.1) whose head reads the whole window: the state at the
# last step beside the mean and the maximum of the states over the stay's steps (issue 24)
# on the synthetic dataset shipped in datasets/synthetic/ (400 stays, 2 tasks): a quick check
# that the model trains on a long-format dataset, in seconds.
# Run: odegrud train --config configs/synthetic/grud_pooled.yaml
data:
  card: datasets/synthetic/synthetic.card.yaml   # the long-format dataset (docs/own_data.md)
  problem: card                                   # the card's labels: [death, long_stay]
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: grud
  hidden: 64
  dropout: 0.3
  # fused: true     # one op with a hand-written backward (f32 CPU); false: the taped reference
  readout: pooled   # last (MODELS.md's GRU-D): the last state alone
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
