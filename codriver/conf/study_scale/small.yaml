# @package _global_
# The study in minutes per run on a busy CPU (a check that it runs end to end, not a result).
total_frames: 512
max_wall_s: 240
collector:
  num_envs: 8
  steps_per_env: 16
algo:
  init_random_frames: 256
  updates_per_batch: 16
  buffer_size: 10_000
  pretrain:
    epochs: 10
    demonstrations:
      frames: 512
env:
  compile: false
  road_bank_size: 4
obs_norm:
  init_steps: 8
eval:
  every_frames: 512
  episodes: 2
  max_steps: 200
  scenes: 0
checkpoint:
  every_frames: 512
hydra:
  launcher:
    n_jobs: 2
  callbacks:
    test_layouts:
      episodes: 2
      max_steps: 200
