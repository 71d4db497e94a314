# The previous bundled model, stage 2 of 2: continue at 256×512 from the 128×256 stage 1
# (configs/previous/resnet18-stage1.yaml) on fresh synthetic rooms (24 × 350 × 4 = 33,600, seeds
# 200,000–233,599, none of stage 1's) with a room behind 80 % of the doorways and openings, in its
# own floor material in half of those scenes and its own walls in 30 %, a cosine learning-rate
# decay and SWA over the last epochs, the network forward under bfloat16 autocast.
#   seg2reg train --config configs/previous/resnet18-stage1.yaml --out runs/resnet18-stage1   # 54.5 min
#   seg2reg train --config configs/previous/resnet18-stage2.yaml --out runs/resnet18-stage2   # stage 2
model:
  backbone: resnet18
  head_dim: 64
  head_stride: 4
  input_height: 256
  input_width: 512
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
