# The one-hour recipe, third try (issue 22): the first try (models/metaworld_fast.yaml) at twice its learning rate
# (ahead on validation layouts after 2,000 steps: results/speed/validation/probe_lr*.yaml), 8,500 steps.
# Train: ecflow train --data data/metaworld --config models/metaworld_fast_lr2.yaml --out models/metaworld_fast_lr2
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
  n_points: 128
  lr: 2.0e-3
  goal_lr: 2.0e-3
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
