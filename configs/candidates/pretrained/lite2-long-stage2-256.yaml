# Stage 2 after the 128×256 budget probe (about 60 min on the 2-core CPU): 256×512 from
# lite2-128-long's SWA weights (twice lite2-128's rooms, about 55 min), on stage 3's data (rooms
# behind 80 % of the openings, hallways 5 %, closets 12 % of which 75 % plain: special_rooms.py)
# with stage 2's learning rate and schedule shape. The two stages take about 115 min against the
# three-stage recipe's 150, with more of it in the cheap 128×256 stage.
#   seg2reg train --config configs/candidates/pretrained/lite2-128-long.yaml --out runs/lite2-128-long
#   seg2reg train --config configs/candidates/pretrained/lite2-long-stage2-256.yaml --out runs/lite2-long-stage2
model:
  backbone: efficientnet_lite2
  head_dim: 64
  head_stride: 4
  input_height: 256
  input_width: 512
  mean: [0.4980392156862745, 0.4980392156862745, 0.4980392156862745]   # (x − 127) / 128, as Lite was trained
  std: [0.5019607843137255, 0.5019607843137255, 0.5019607843137255]
init_checkpoint: runs/lite2-128-long/last.pt
finetune: {freeze_batchnorm: true, frozen_stages: 0}
optim: {lr: 0.0004, backbone_lr_scale: 0.5, warmup_steps: 100, lr_schedule: cosine, min_lr: 0.00001}
precision: fp32
schedule: {epochs: 12, iterations_per_epoch: 220, batch_size: 4, swa_fraction: 0.2, log_every: 10}
data:
  train: {kind: generator, options: {n: 200000, seed: 200000, synth: {adjacent_room_probability: 0.8,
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
seed: 1
device: auto
workers: 1
