# The release for AVDC's protocol (issue 20), its fourth stage: the same recipe again (random shifts of up
# to 8 px included), a warm restart of 8,000 steps from stage 3, whose held-out flow error still fell (1.35 -> 1.20 px).
# Train: ecflow train --data data/metaworld_avdc --config models/metaworld_avdc.yaml \
#            --init models/metaworld_avdc_stage3/model.pt --out models/metaworld_avdc
# (trained as models/metaworld_avdc_stage4.yaml from models/metaworld_avdc_r3/ into models/metaworld_avdc_r4/)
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
  steps: 8000
  batch_size: 16
  n_points: 128
  lr: 3.0e-4
  goal_lr: 3.0e-4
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
  shift_px: 8
