# Stage 2 of the frozen-stem Lite2 recipe (about 65 min on the 2-core CPU): 256×512 from stage 1's
# weights with strides 2–8 still frozen, one stage on the data of lite2-stage3-256-closets.yaml
# (rooms behind 80 % of the openings, hallways 8 %, closets 12 % of the scenes of which 75 % plain)
# in place of that recipe's stages 2 and 3 (15,000 rooms against their 22,880).
#   seg2reg train --config configs/candidates/pretrained/lite2f3-128.yaml --out runs/lite2f3-128
#   seg2reg train --config configs/candidates/pretrained/lite2f3-stage2-256.yaml --out runs/lite2f3-stage2
model:
  backbone: efficientnet_lite2
  head_dim: 64
  head_stride: 4
  input_height: 256
  input_width: 512
  mean: [0.4980392156862745, 0.4980392156862745, 0.4980392156862745]   # (x − 127) / 128, as Lite was trained
  std: [0.5019607843137255, 0.5019607843137255, 0.5019607843137255]
init_checkpoint: runs/lite2f3-128/last.pt
finetune: {freeze_batchnorm: true, frozen_stages: 3}
optim: {lr: 0.0004, backbone_lr_scale: 0.5, warmup_steps: 100, lr_schedule: cosine, min_lr: 0.000001}
precision: fp32
schedule: {epochs: 15, iterations_per_epoch: 250, batch_size: 4, swa_fraction: 0.2, log_every: 10}
data:
  train: {kind: generator, options: {n: 200000, seed: 200000, synth: {adjacent_room_probability: 0.8,
          adjacent_floor_probability: 0.5, adjacent_wall_probability: 0.3, hallway_probability: 0.08,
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
