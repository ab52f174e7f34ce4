# @package _global_
# codriver-train +experiment=race_limit: the default race experiment (PPO, procedural circuits,
# zero-shot on the real ones) run longer, for laps close to the reference (lap_time_ratio).
# A frame budget, with the wall clock as a guard only (3 h): 4x the default's frames, so the
# learning rate decays over 140 M frames; two 256-wide layers per network (the default's 128 lap
# procedural circuits but plateau; more frames feed a larger network); evaluations every 2 M
# frames on the 8 held-out circuits.
defaults:
  - override /algo: ppo
  - override /env: race
total_frames: 140_000_000
max_wall_s: 10_800
network:
  actor: [256, 256]
  critic: [256, 256]
eval:
  every_frames: 2_000_000
checkpoint:
  every_frames: 4_000_000
