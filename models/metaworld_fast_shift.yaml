# The one-hour recipe (issue 22), second try: the first (metaworld_fast.yaml) plus the release's random-shift augmentation
# (chosen on validation seeds 25-27, docs/training.md), 7,200 steps: an hour at 0.5 s per step, this machine's slower state.
# Train: ecflow train --data data/metaworld --config models/metaworld_fast_shift.yaml --out models/metaworld_fast_shift
model:
  horizon: 8
  image_size: [128, 96]     # the dataset's model copy (w, h)
  width: 128
  depth: 4
  heads: 4
  mlp_ratio: 4.0
  goal_branch: true
  goal_size: [64, 48]
  goal_patch: 8
  goal_width: 128
  goal_depth: 2
  text_encoder: minilm
  diffusion_steps: 1000
train:
  steps: 7200
  batch_size: 16
  n_points: 128
  lr: 1.0e-3
  goal_lr: 1.0e-3
  weight_decay: 0.01
  warmup: 200
  grad_clip: 1.0
  ema_decay: 0.999
  goal_loss_weight: 0.4
  start: mixed
  samples_per_episode: 8
  shift_px: 8
  seed: 0
  threads: 2
  log_every: 25
  checkpoint_every: 500
