# The robosuite Panda flow model on 50 fps demos (issue 21): the Meta-World model's design, warm-started from its
# realistic stage 1 (models/metaworld_realistic_stage1), then one cosine run of 10,000 steps at 1e-3 on
# data/robosuite_50fps (5 demos per task at 50 fps, lk+kinematic tracks, the kinematic mask: no simulator truth).
# The length and rate are the simulator-track yardstick's two stages in one (3,000 steps, then 7,000 at 1e-3:
# models/robosuite_oracle/README.md). Train:
# ecflow train --data data/robosuite_50fps --config models/robosuite_50fps.yaml --init models/metaworld_realistic_stage1/model.pt --out out/robosuite_50fps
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
  steps: 10000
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
  checkpoint_every: 250
