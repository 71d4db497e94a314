# Short-budget candidate: lite2-128.yaml (the same 12,600 rooms) with the stem and pyramid levels
# 1–2 (strides 2–8) frozen at their ImageNet weights (finetune.frozen_stages 3); scored in MODEL_CARD.md.
# Frozen, they cost no backward pass (1.43× the images/s of Lite2 at 256×512 in
# `bench/bench_train.py --backbones efficientnet_lite2 --frozen-stages 0 3 --height 256 --batch 4
# --cameras 8`), and their photo-level filters cannot drift towards rendered textures.
#   seg2reg train --config configs/candidates/pretrained/lite2f3-128.yaml --out runs/lite2f3-128
model:
  backbone: efficientnet_lite2
  head_dim: 64
  head_stride: 4
  input_height: 128
  input_width: 256
  mean: [0.4980392156862745, 0.4980392156862745, 0.4980392156862745]   # (x − 127) / 128, as Lite was trained
  std: [0.5019607843137255, 0.5019607843137255, 0.5019607843137255]
backbone_weights: imagenet
finetune: {freeze_batchnorm: true, frozen_stages: 3}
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
