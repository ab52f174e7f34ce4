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
# ABS on: the race paper's car (the race_car preset) has none, and its peak braking sits just past
# rear-wheel lock-up, which PPO did not learn to approach in 20-40 M frames (the paper trains for
# about 1e9 steps); with ideal ABS full pedal is the strongest braking. The paper's car (20 M
# frames, 10-15 m widths) lapped no real circuit; with ABS and the widths below two seeds lapped
# Brands Hatch; adding the hairpins (35 M frames) the run lapped Zandvoort, Brands Hatch and
# Silverstone. env.vehicle_params.abs_on=0.0 drives the paper's car.
vehicle_params:
  abs_on: 1.0
# Track widths down to 7 m, as at the real circuits' chicanes (half-widths from 3.5 m).
circuit_width_m: [7.0, 15.0]
# Hairpin fingers: the real circuits have 0.62 corners a lap over 120 degrees under 20 m radius,
# the plain bank 0.02, this one 0.50 (roads.add_hairpins).
circuit_hairpin_probability: 0.1
