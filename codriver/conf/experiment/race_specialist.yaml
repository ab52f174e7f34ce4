# @package _global_
# codriver-train +experiment=race_specialist env.track=<track CSV>: PPO on one real circuit, as the
# race paper trains (goal: a lap within 1.10 x the centre-line reference in 60 minutes).
# Training starts anywhere on that lap at 25 m/s (the default race env's random starts); the
# evaluation drives the same circuit from a standing start: one episode (the policy and the start
# are deterministic, so more would repeat it), every 1 M frames. best.pt is the fastest lap
# (lowest eval/lap_time_ratio; no lap is never best). 70 M frames, about 60 minutes at the default
# run's pace on 2 CPU cores; the wall clock (60 minutes) is a guard only.
defaults:
  - override /algo: ppo
  - override /env: race
env:
  track: grand_prix   # the circuit: a built-in name or a track CSV (env.track=/path/to/BrandsHatch.csv)
total_frames: 70_000_000
max_wall_s: 3600
eval:
  episodes: 1
checkpoint:
  best_metric: -eval/lap_time_ratio
