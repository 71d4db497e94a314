# Short-budget control (about 30 min on the 2-core CPU): the bundled model's stage 1 (ResNet-18
# from random weights at 128×256 under bf16 autocast, lr 5e-4) on the pretrained candidates'
# budget and cosine schedule.
#   seg2reg train --config configs/candidates/pretrained/resnet18-scratch-128.yaml --out runs/resnet18-scratch-128
model:
  backbone: resnet18
  head_dim: 64
  head_stride: 4
  input_height: 128
  input_width: 256
optim: {lr: 0.0005, warmup_steps: 100, lr_schedule: cosine, min_lr: 0.00001}
precision: bf16
schedule: {epochs: 6, iterations_per_epoch: 825, batch_size: 4, swa_fraction: 0.2, log_every: 10}
data:
  train: {kind: generator, options: {n: 200000, seed: 0}}
  val: {kind: generator, options: {n: 16, seed: 900000}}
augment:
  layout_warp: {flip_probability: 0.5, rotation_probability: 1.0, stretch_probability: 0.3,
                camera_height_probability: 0.3, perturbation_probability: 0.2}
  randaugment: {n_ops: 2, magnitude: 5}
rendering:
  n_secondary: 8
  secondary_rays: 128
  n_samples: 512
  far: 16.0
seed: 0
device: auto
workers: 1
