# `egotrav benchmark --config data/benchmark/benchmark.yaml --out out/benchmark [--quick]`
# The paper's Table I on the bundled sample: 16 automatically labelled keyframes of the GoPro walk (none
# within 1 s of a hand-labelled frame), scored on the walk's two hand-labelled frames. Offline defaults:
# every model from scratch or random; give --init and --semantic-model weights for the paper's setting.
dataset: dataset
labelled: ../gopro_max_walk/labels
train:
  loss: bce
  epochs: 1000
  batch_size: 8
  lr: 0.001
  image_size: 240
  steps: 16  # optimiser steps per trained row and for the autoencoder (a minute each here): the same model on every machine
autoencoder:
  steps: 60  # its steps are cheap: 60 of them take about the minute the trained rows' 16 take here
