# Candidate on the short schedule: the default config's data, augmentation and losses for
# 400 steps (2 epochs × 200 × 4 images, no SWA), to compare with the default run's step-400 log.
#   seg2reg train --config configs/candidates/resnet18-stride2.yaml --out runs/candidate-resnet18-stride2
model:
  backbone: resnet18
  head_dim: 64
  head_stride: 2
  input_height: 256
  input_width: 512
data:
  train: {kind: generator, options: {n: 200000, seed: 0}}
  val: {kind: generator, options: {n: 16, seed: 900000}}
augment:
  layout_warp: {flip_probability: 0.5, rotation_probability: 1.0, stretch_probability: 0.3,
                camera_height_probability: 0.3, perturbation_probability: 0.2}
  randaugment: {n_ops: 2, magnitude: 5}
optim: {lr: 0.0005}
schedule:
  epochs: 2
  iterations_per_epoch: 200
  batch_size: 4
  swa_fraction: 0.0
  log_every: 10
rendering:
  n_secondary: 8
  secondary_rays: 128
  n_samples: 512
  far: 16.0
seed: 0
device: auto
workers: 1
