# @package _global_
# The study sized for about 40 minutes on 2 cores: 30 jobs (hug_td3, iarl_td3 in both forms, hirl_td3
# and td3 once, x 5 seeds), 2 at a time, one thread each. 5 440 frames per run (11 % of the released
# script's 50 000 steps; sigma anneals only from 0.5 to about 0.37), one gradient step per frame as at
# full scale: 40 slots, one per participant, 8 steps each = 320 frames and 320 updates per batch (the
# first batch uniform warm-up). Measured on the busy 2-core machine (one hug_td3 job at 4 800 frames:
# 134 CPU-s in all): 13-16 ms of CPU per gradient step (Hug-DRL's code form about 2 ms more), 0.7 ms
# per collected frame, about 75 CPU-s per job for the rest (start, 16 384 demonstration frames and
# pre-training, two evaluations, the five test layouts when their episodes end early): about 150 CPU-s
# per job, 30 x 150 / 2 = 38 min. A policy that stalls on a test layout drives its 1000 steps there:
# up to 150 CPU-s more per job.
total_frames: 5_440
max_wall_s: null
collector:
  num_envs: 40
  steps_per_env: 8
algo:
  updates_per_batch: 320
  pretrain:
    demonstrations:
      frames: 16_384
eval:
  every_frames: 1_000_000  # an evaluation at the start and one at the end: the study reads the test layouts
  episodes: 8
  max_steps: 300
  scenes: 0
hydra:
  launcher:
    n_jobs: 2
  callbacks:
    test_layouts:
      episodes: 8
      plots: false
