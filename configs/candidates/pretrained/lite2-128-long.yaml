# Budget probe (about 60 min on the 2-core CPU): lite2-128.yaml with twice the rooms (12 epochs),
# to measure how far the cheap 128×256 stage of a Lite2 recipe scales before the 256×512 stages.
#   seg2reg train --config configs/candidates/pretrained/lite2-128-long.yaml --out runs/lite2-128-long
model:
  backbone: efficientnet_lite2
  head_dim: 64
  head_stride: 4
  input_height: 128
  input_width: 256
  mean: [0.4980392156862745, 0.4980392156862745, 0.4980392156862745]   # (x − 127) / 128, as Lite was trained
  std: [0.5019607843137255, 0.5019607843137255, 0.5019607843137255]
backbone_weights: imagenet
finetune: {freeze_batchnorm: true, frozen_stages: 0}
optim: {lr: 0.0006, backbone_lr_scale: 0.5, warmup_steps: 100, lr_schedule: cosine, min_lr: 0.00001}
precision: fp32
schedule: {epochs: 12, iterations_per_epoch: 525, batch_size: 4, swa_fraction: 0.2, log_every: 10}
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
