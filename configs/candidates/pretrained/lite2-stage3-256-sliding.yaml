# Stage 3, variant (about 29 min on the 2-core CPU alone): lite2-stage3-256-closets.yaml with 60 % of
# its plain closets given a longest wall that is all opening, sliding leaves stacked at one end
# (special_rooms.sliding_closet_openings), as the ZInD closets have; all else, seeds included, equal.
# Stage 3 is a short polish at 256×512 from stage 2's weights (a third of its learning rate).
#   seg2reg train --config configs/candidates/pretrained/lite2-128.yaml --out runs/lite2-128
#   seg2reg train --config configs/candidates/pretrained/lite2-stage2-256-rooms.yaml --out runs/lite2-stage2
#   seg2reg train --config configs/candidates/pretrained/lite2-stage3-256-closets.yaml --out runs/lite2-stage3
#   seg2reg train --config configs/candidates/pretrained/lite2-stage3-256-sliding.yaml --out runs/lite2-stage3-sliding
model:
  backbone: efficientnet_lite2
  head_dim: 64
  head_stride: 4
  input_height: 256
  input_width: 512
  mean: [0.4980392156862745, 0.4980392156862745, 0.4980392156862745]   # (x − 127) / 128, as Lite was trained
  std: [0.5019607843137255, 0.5019607843137255, 0.5019607843137255]
init_checkpoint: runs/lite2-stage2/last.pt
finetune: {freeze_batchnorm: true, frozen_stages: 0}
optim: {lr: 0.00015, backbone_lr_scale: 0.5, warmup_steps: 50, lr_schedule: cosine, min_lr: 0.000001}
precision: fp32
schedule: {epochs: 6, iterations_per_epoch: 220, batch_size: 4, swa_fraction: 0.34, log_every: 10}
data:
  train: {kind: generator, options: {n: 200000, seed: 400000, synth: {adjacent_room_probability: 0.8,
          adjacent_floor_probability: 0.5, adjacent_wall_probability: 0.3, hallway_probability: 0.05,
          closet_probability: 0.12, plain_closet_probability: 0.75,
          sliding_closet_probability: 0.6}}}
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
