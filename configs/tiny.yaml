# A tiny CPU run (< 1 min on 2 cores): painted rooms at 64×128, resnet18, 3 short epochs with SWA.
#   seg2reg train --config configs/tiny.yaml --out runs/tiny
model:
  backbone: resnet18
  head_dim: 16
  input_height: 64
  input_width: 128
data:
  train: {kind: painted, options: {n: 16, seed: 0}}
  val: {kind: painted, options: {n: 2, seed: 1000}}
augment:
  layout_warp: {flip_probability: 0.5, rotation_probability: 1.0, stretch_probability: 0.0,
                camera_height_probability: 0.0, perturbation_probability: 0.0}
  luminance_jitter: {}
optim: {lr: 0.001}
schedule:
  epochs: 3
  iterations_per_epoch: 3
  batch_size: 2
  swa_fraction: 0.34
  log_every: 2
rendering:
  n_secondary: 8
  secondary_rays: 64
  n_samples: 256
  far: 16.0
seed: 0
device: cpu
workers: 0
