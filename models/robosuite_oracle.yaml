# The robosuite Panda flow model on the simulator's tracks (issue 21, a yardstick): models/robosuite.yaml with one
# factor swapped, the training tracks: data/robosuite_oracle is built from the same videos (data/robosuite_videos)
# with --tracker oracle --mask simulator. Simulator truth in its data: it measures what the tracks cost, it is not
# the realistic release. Train:
# ecflow train --data data/robosuite_oracle --config models/robosuite_oracle.yaml --init models/metaworld_realistic_stage1/model.pt --out out/robosuite_oracle
# (stage 1: weights not kept, SHA-256 9c30d641ae7432cd; stage 2 is models/robosuite_oracle_stage2.yaml)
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
