# The robosuite Panda flow model with the hand's roll kept (issue 21, eleventh session): models/robosuite_50fps_dfit25
# (the release) fine-tuned 4,000 steps at 1e-3 on data/robosuite_50fps_roll25: the same seeds 100-124 of Lift, Stack,
# PickPlaceCan and Door; Door recorded again with the expert turning the lever 1.45 rad and tracked (code abb12d7)
# with the lighter hand-orientation prior of a fit laid on the depth; Lift, Stack and PickPlaceCan's episodes are
# data/robosuite_50fps_dfit25's (code 1d697ca: their experts are unchanged, and the prior moves their fitted hand's
# p90 orientation error by at most 0.4 degrees and its max by 3.5, docs/perception.md). No simulator truth. Build, train:
# ecflow data collect-robosuite --tasks Door --episodes 25 --first-seed 100 --depth-sensor d435 --keep-videos data/robosuite_videos50_door145 --out data/robosuite_50fps_roll25 --workers 2
# cp -r data/robosuite_50fps_dfit25/episodes/{Lift,Stack,PickPlaceCan}_seed1{00..24} data/robosuite_50fps_roll25/episodes/
# ecflow train --data data/robosuite_50fps_roll25 --config models/robosuite_50fps_roll25.yaml --init models/robosuite_50fps_dfit25/model.pt --out out/robosuite_50fps_roll25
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
