# The robosuite Panda flow model (issue 21): the Meta-World model's design, warm-started from its realistic stage 1
# (models/metaworld_realistic_stage1: a flow prior and image features from another robot), fine-tuned with random
# shifts on data/robosuite (5 demos per task, lk+kinematic tracks). Train:
# ecflow train --data data/robosuite --config models/robosuite.yaml --init models/metaworld_realistic_stage1/model.pt --out models/robosuite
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
  steps: 3000
  batch_size: 16
  n_points: 128
  lr: 3.0e-4
  goal_lr: 3.0e-4
  weight_decay: 0.01
  warmup: 100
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
