# The previous bundled model's stage 1 (MODEL_CARD.md): ResNet-18 at 256×512 in float32
# from scratch (12 × 200 × 4 = 9,600 rooms, seeds 0–9,599, 53.7 min). The earlier stage-2
# candidates (configs/candidates/stage2-adjacent-rooms.yaml) start from it.
#   seg2reg train --config configs/candidates/stage1-256-fp32.yaml --out runs/stage1-256-fp32
model:
  backbone: resnet18
  head_dim: 64
  head_stride: 4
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
  epochs: 12
  iterations_per_epoch: 200
  batch_size: 4
  swa_fraction: 0.2
  log_every: 10
rendering:
  n_secondary: 8
  secondary_rays: 128
  n_samples: 512
  far: 16.0
seed: 0
device: auto
workers: 1
