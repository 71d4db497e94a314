# Short-budget candidate (about 30 min on the 2-core CPU), not yet trained: lite0-128.yaml with the
# generator's real-room failure types in its data: door-lined hallways in 10 % of the scenes,
# walk-in closets (shelving, opening onto a room behind) in 10 %, and a room behind 80 % of the
# doorways and openings in floors and walls of their own materials, as in the bundled stage 2.
# Its score minus lite0-128's (same budget, same seeds) is the effect of those settings.
#   seg2reg train --config configs/candidates/pretrained/lite0-128-rooms.yaml --out runs/lite0-128-rooms
model:
  backbone: efficientnet_lite0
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
schedule: {epochs: 6, iterations_per_epoch: 720, batch_size: 4, swa_fraction: 0.2, log_every: 10}
data:
  train: {kind: generator, options: {n: 200000, seed: 0, synth: {hallway_probability: 0.1, closet_probability: 0.1,
          adjacent_room_probability: 0.8, adjacent_floor_probability: 0.5, adjacent_wall_probability: 0.3}}}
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
