# The one-hour recipe's first stage (issue 22, fourth try): the release's model from scratch, 6,000 steps at
# learning rate 1e-3, then models/metaworld_hour.yaml's shift stage (the release's last stage, shortened).
# Train: ecflow train --data data/metaworld --config models/metaworld_hour_stage1.yaml --out models/metaworld_hour_stage1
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
  steps: 6000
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
  seed: 0
  threads: 2
  log_every: 25
  checkpoint_every: 500
