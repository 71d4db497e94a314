# Baseline (issue 24): the LED²-Net-style decoder (seg2reg.model.decoders.led2) on the recipe of
# configs/candidates/pretrained/lite2-128.yaml: EfficientNet-Lite2 from ImageNet at 128×256, 6 epochs ×
# 525 iterations × batch 4, the same optimiser, data, augmentation and seed. Only model.decoder differs
# (column_dim 256 is its default; head_dim, head_stride and the rendering section are Seg2Reg's, unused).
# Its loss: the layout-depth L1, loss.layout_depth = 1 (the defaults).
# The Seg2Reg reference at this budget: runs/lite2-128.
#   seg2reg train --config configs/candidates/decoders/led2-lite2-128.yaml --out runs/led2-lite2-128
model:
  backbone: efficientnet_lite2
  head_dim: 64
  head_stride: 4
  input_height: 128
  input_width: 256
  decoder: led2
  column_dim: 256
  mean: [0.4980392156862745, 0.4980392156862745, 0.4980392156862745]   # (x − 127) / 128, as Lite was trained
  std: [0.5019607843137255, 0.5019607843137255, 0.5019607843137255]
backbone_weights: imagenet
finetune: {freeze_batchnorm: true, frozen_stages: 0}
optim: {lr: 0.0006, backbone_lr_scale: 0.5, warmup_steps: 100, lr_schedule: cosine, min_lr: 0.00001}
precision: fp32
schedule: {epochs: 6, iterations_per_epoch: 525, batch_size: 4, swa_fraction: 0.2, log_every: 10}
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
