# Replicate of the default model's stage 2 (configs/default-finetune.yaml) with other rooms
# (seeds from 300,000) and another training seed, from the same stage 1 checkpoint: how far two
# runs of this stage differ on each evaluation set (recipe noise), declared before it ran. Not a
# candidate for shipping.
#   seg2reg train --config configs/default.yaml --out runs/default   # stage 1, as for the default
#   seg2reg train --config configs/candidates/pretrained/default-finetune-replicate.yaml --out runs/replicate
model:
  backbone: efficientnet_lite2
  head_dim: 64
  head_stride: 4
  input_height: 256
  input_width: 512
  mean: [0.4980392156862745, 0.4980392156862745, 0.4980392156862745]   # (x − 127) / 128, as Lite was trained
  std: [0.5019607843137255, 0.5019607843137255, 0.5019607843137255]
init_checkpoint: runs/default/last.pt
finetune: {freeze_batchnorm: true, frozen_stages: 0}
optim: {lr: 0.0004, backbone_lr_scale: 0.5, warmup_steps: 100, lr_schedule: cosine, min_lr: 0.00001}
precision: fp32
schedule: {epochs: 12, iterations_per_epoch: 220, batch_size: 4, swa_fraction: 0.2, log_every: 10}
data:
  train: {kind: generator, options: {n: 200000, seed: 300000, synth: {adjacent_room_probability: 0.8,
          adjacent_floor_probability: 0.5, adjacent_wall_probability: 0.3, hallway_probability: 0.05,
          closet_probability: 0.12, plain_closet_probability: 0.75}}}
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
seed: 2
device: auto
workers: 1
