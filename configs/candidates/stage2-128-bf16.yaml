# Candidate (MODEL_CARD.md; scored, not shipped): the whole recipe at 128×256. Stage 2 as
# configs/previous/resnet18-stage2.yaml (bf16, 24 × 350 × 4 rooms with rooms behind openings in their own
# materials, cosine decay, SWA) but at 128×256, from the 128×256 stage 1 of configs/previous/resnet18-stage1.yaml.
#   seg2reg train --config configs/previous/resnet18-stage1.yaml --out runs/resnet18-stage1
#   seg2reg train --config configs/candidates/stage2-128-bf16.yaml --out runs/stage2-128-bf16
model:
  backbone: resnet18
  head_dim: 64
  head_stride: 4
  input_height: 128
  input_width: 256
init_checkpoint: runs/resnet18-stage1/last.pt
data:
  train: {kind: generator, options: {n: 200000, seed: 200000, synth: {adjacent_room_probability: 0.8,
          adjacent_floor_probability: 0.5, adjacent_wall_probability: 0.3}}}
  val: {kind: generator, options: {n: 16, seed: 900000}}
augment:
  layout_warp: {flip_probability: 0.5, rotation_probability: 1.0, stretch_probability: 0.3,
                camera_height_probability: 0.3, perturbation_probability: 0.2}
  randaugment: {n_ops: 2, magnitude: 5}
optim: {lr: 0.0004, lr_schedule: cosine, min_lr: 0.00001}
schedule:
  epochs: 24
  iterations_per_epoch: 350
  batch_size: 4
  swa_fraction: 0.2
  log_every: 10
rendering:
  n_secondary: 8
  secondary_rays: 128
  n_samples: 512
  far: 16.0
seed: 1
device: auto
precision: bf16
workers: 1
