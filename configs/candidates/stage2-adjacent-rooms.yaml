# Candidate (MODEL_CARD.md, "Rooms behind openings"; scored, not shipped): stage 2 of the
# recipe of the time with a room behind 80 % of the doorways and openings (generator 3 otherwise),
# from the 256×512 stage 1 (configs/candidates/stage1-256-fp32.yaml). 119.6 min on the 2-core CPU.
#   seg2reg train --config configs/candidates/stage2-adjacent-rooms.yaml --out runs/stage2-adjacent
model:
  backbone: resnet18
  head_dim: 64
  head_stride: 4
  input_height: 256
  input_width: 512
init_checkpoint: runs/stage1-256-fp32/last.pt
data:
  train: {kind: generator, options: {n: 200000, seed: 200000, synth: {adjacent_room_probability: 0.8}}}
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
