# @package _global_
# Seconds-long runs (tests, CI, trying a config): a few small batches, tiny evaluations and road
# banks. The algorithm's own sizes shrink in scale_algo/smoke_<algo>.yaml.
total_frames: 2048
collector:
  num_envs: 16
  steps_per_env: 16
env:
  road_bank_size: 4
  compile: false
eval:
  every_frames: 1024
  episodes: 2
  max_steps: 200
  scenes: 1
checkpoint:
  every_frames: 1024
obs_norm:
  init_steps: 8
progress:
  log_every_s: 5.0
