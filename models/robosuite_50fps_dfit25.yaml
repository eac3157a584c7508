# The robosuite Panda flow model on 25 depth-laid demos a task (issue 21): models/robosuite_50fps_dfit (the release)
# fine-tuned 4,000 steps at 1e-3 on data/robosuite_50fps_dfit25: the 100 kept 50 fps recordings (seeds 100-124 of
# Lift, Stack, PickPlaceCan and Door), tracked by lk+kinematic with each frame's fit laid on the depth of the
# D400-class sensor model, the kinematic mask; no simulator truth. Build (resumes; with the recordings kept in
# data/robosuite_videos50, add --from-videos data/robosuite_videos50 and drop --keep-videos), train:
# ecflow data collect-robosuite --tasks Lift,Stack,PickPlaceCan,Door --episodes 25 --first-seed 100 --depth-sensor d435 --keep-videos data/robosuite_videos50 --out data/robosuite_50fps_dfit25 --workers 2
# ecflow train --data data/robosuite_50fps_dfit25 --config models/robosuite_50fps_dfit25.yaml --init models/robosuite_50fps_dfit/model.pt --out out/robosuite_50fps_dfit25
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
