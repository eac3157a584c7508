# Stage 2 of the robosuite model on the simulator's tracks (issue 21, a yardstick): a warm restart of
# models/robosuite_oracle (3,000 steps) for 7,000 steps at the one-hour recipe's learning rate (1e-3,
# models/metaworld_fast.yaml): after 3,000 steps the model still missed its own training episodes by 4.5-14 px
# and their fingers' closure. Train:
# ecflow train --data data/robosuite_oracle --config models/robosuite_oracle_stage2.yaml --init out/robosuite_oracle/model.pt --out models/robosuite_oracle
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
  steps: 7000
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
