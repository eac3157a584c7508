# The robosuite Panda flow model on the 50 fps demos re-tracked with the fingers' opening read from depth (issue
# 21): models/robosuite_50fps fine-tuned 4,000 steps at 3e-4 on data/robosuite_50fps_depth (the same 20 recordings,
# their depth through the D400-class sensor model, lk+kinematic tracks whose fingers follow the depth). Build, train:
# ecflow data collect-robosuite --tasks Lift,Stack,PickPlaceCan,Door --episodes 5 --from-videos data/robosuite_videos50 --depth-sensor d435 --out data/robosuite_50fps_depth --workers 2
# ecflow train --data data/robosuite_50fps_depth --config models/robosuite_50fps_depth.yaml --init models/robosuite_50fps/model.pt --out out/robosuite_50fps_depth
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
  steps: 4000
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
