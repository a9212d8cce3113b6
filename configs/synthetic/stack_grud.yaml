# GRU-D stacked with the gradient-boosted trees (issue 24's hybrid): both members
# trained on the fold as they are alone (GRU-D by this config's optimizer and training
# sections), their logits mixed per task with the weight fitted on the validation split.
# Run: odegrud train --config configs/synthetic/stack_grud.yaml [--fold K] [--seed S]
data:
  card: datasets/synthetic/synthetic.card.yaml   # the long-format dataset (docs/own_data.md)
  problem: card                                   # the card's labels: [death, long_stay]
  resolution_minutes: 60
  split_seed: 0
  exclude_channels: []
model:
  kind: stack
  # The neural member: GRU-D exactly as configs/synthetic/grud.yaml trains it.
  neural:
    kind: grud
    hidden: 64
    dropout: 0.3
  # The tree member: configs/synthetic/gbdt.yaml's settings (all defaults).
  trees: {}
  # null: each task's weight of the neural logit fitted on the validation split
  # (grid 0, 0.05, ..., 1); a number fixes it.
  neural_weight: null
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
