# The one-hour recipe, fifth try (issue 22): the first try's one cosine run from scratch at 1e-3 with 64 points
# per sample instead of 128 (the model's step 22-25 % cheaper, measured), 8,500 steps.
# Train: ecflow train --data data/metaworld --config models/metaworld_fast64.yaml --out models/metaworld_fast64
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
  steps: 8500
  batch_size: 16
  n_points: 64
  lr: 1.0e-3
  goal_lr: 1.0e-3
  weight_decay: 0.01
  warmup: 200
  grad_clip: 1.0
  ema_decay: 0.999
  goal_loss_weight: 0.4
  start: mixed
  samples_per_episode: 8
  seed: 0
  threads: 2
  log_every: 25
  checkpoint_every: 500
