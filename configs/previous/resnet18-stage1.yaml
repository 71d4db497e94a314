# The previous bundled model (until the Lite2 default), stage 1 of 2: ResNet-18 trained from
# scratch at a quarter of the pixels (128×256) under bfloat16 autocast, on rooms rendered on the
# fly by the synthetic generator, on a 2-core CPU (12 × 680 × 4 = 32,640 rooms, seeds 0–32,639,
# 54.5 min). Stage 2 (configs/previous/resnet18-stage2.yaml) continues at 256×512 from its
# weights: the network is fully convolutional (progressive resizing; MODEL_CARD.md).
#   seg2reg train --config configs/previous/resnet18-stage1.yaml --out runs/resnet18-stage1
model:
  backbone: resnet18
  head_dim: 64
  head_stride: 4
  input_height: 128
  input_width: 256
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
  iterations_per_epoch: 680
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
precision: bf16
workers: 1
