# The robosuite simulator-track yardstick on 25 demos per task (issue 21, a yardstick: simulator truth in its
# data): models/robosuite_oracle (5 demos a task) fine-tuned 4,000 steps at 1e-3 on data/robosuite_oracle25,
# seeds 100-124 of each task recorded at 50 fps (`agentview`) and tracked by the simulator. It measures whether
# the number of demos mends where the learned hand goes; the realistic tracks of the same videos come after
# (--from-videos). Build, train:
# ecflow data build data/robosuite_videos50 --tracker oracle --mask simulator --points 1024 --out data/robosuite_oracle25 --workers 2
# ecflow data collect-robosuite --tasks Lift,Stack,PickPlaceCan,Door --episodes 20 --first-seed 105 --every-ticks 20 --tracker oracle --mask simulator --out data/robosuite_oracle25 --keep-videos data/robosuite_videos50 --workers 2
# ecflow train --data data/robosuite_oracle25 --config models/robosuite_oracle25.yaml --init models/robosuite_oracle/model.pt --out models/robosuite_oracle25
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
