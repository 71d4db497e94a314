# The bundled default model, stage 2 of 2: 256×512 from stage 1's SWA weights
# (configs/default.yaml) on fresh rooms (12 × 220 × 4 = 10,560, seeds from 200,000) with a room
# behind 80 % of the openings (own floor 50 %, own walls 30 %), door-lined hallways in 5 % of the
# scenes and walk-in closets in 12 %, 75 % of them plain (special_rooms.py); Adam lr 4e-4,
# backbone × 0.5, cosine to 1e-5, SWA over the last 20 %; float32. 70 min alone on 2 cores at its
# median 2.5 images/s (75.6 min as run, beside other work), so the recipe takes about 125 min
# alone (148 as run). Declared as configs/candidates/pretrained/lite2-long-stage2-256.yaml.
#   seg2reg train --config configs/default.yaml --out runs/default                    # stage 1
#   seg2reg train --config configs/default-finetune.yaml --out runs/default-finetune  # stage 2
#   (either with --resume after a stop)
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
