# Race scenario (race paper 004): closed track, laps, progress reward, termination penalties.
# Every RaceConfig field (codriver/envs/config.py) is a typed key: env.lidar_rays=9, env.track=<CSV>.
# track: null drives the procedural circuit bank; the evaluation draws from the held-out bank.
defaults:
  - /schema/env@_here_: race_env
  - _self_
track: null
# The compiled step is about 2x faster per PPO iteration at 256 envs (codriver-bench ppo --compile);
# it costs about 15 s of compilation per env (training and evaluation), so scale=smoke turns it off.
compile: true
# Training episodes start anywhere on the lap at 25 m/s, so every corner is met at speed from the
# first batch (with standing starts at the line PPO learned full throttle long before braking);
# evaluation starts standing at the start line (conf/eval_env/race.yaml). start_speed_min_mps=0
# draws training start speeds in [0, 25] m/s instead.
random_start: true
start_speed_mps: 25.0
start_speed_min_mps: null
