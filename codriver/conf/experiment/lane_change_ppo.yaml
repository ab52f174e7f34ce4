# @package _global_
# The lane-change paper's PPO: separate actor and critic MLPs 500-300-100, tanh.
defaults:
  - override /algo: ppo
  - override /env: lane_change
  - override /network: lane_change
env:
  # One pedal: an untrained TanhNormal actor holds each action at the middle of its box, and with
  # two pedals that is half throttle and half brake, which stops the car within seconds; PPO then
  # learns to stand still, where nothing can happen. The one pedal's middle is coasting.
  action_layout: throttle_brake
  # The expert's lane choices weigh the speeds of the vehicles ahead and behind in each lane; observed,
  # they took the clone from 0.86 to 0.93 of held-out episodes reaching the end (docs/results.md).
  observe_lane_speeds: true
  vehicle_params:
    # The road car's +-0.6 rad at steer = +-1 puts a lane change at 25 m/s (about 0.008 rad) at 1 % of
    # the action range, below the policy's exploration noise and its cloning error. +-0.1 rad still
    # reaches the tyres' limit above 16 m/s (wheelbase 2.6 m, mu 1) and turns on a 26 m radius.
    max_steer_rad: 0.1
algo:
  # Behavioural cloning of the traffic expert before PPO starts, from DART demonstrations (the
  # expert's executed action carries noise, its label does not), so the policy also learns the
  # way back from the states its own errors lead to.
  pretrain:
    enabled: true
    epochs: 20
    batch_size: 1024
    lr_end: 0.0
    # The clone is driven by its deterministic action, tanh(loc): fitted to the labels by squared error
    # it reached the end in 0.87 of 256 held-out episodes, by the likelihood 0.76 (docs/results.md).
    loss_function: l2
    demonstrations:
      frames: 262_144
      noise_std: 0.3
    # DAgger: the clone drives, the expert labels what it meets. The clone rear-ends stopped cars
    # (collisions 0.25-0.30); six rounds took held-out success from 0.66-0.70 to 0.77-0.78
    # (docs/results.md), in about 15 of the run's 30 minutes.
    dagger:
      rounds: 6
      frames: 65_536
      epochs: 8
  # Fine-tuning the clone: at 2.5e-4 PPO pulled its success down from 0.70 to 0.42-0.55 in 30 minutes,
  # at 5e-5 it stayed at 0.58-0.69 (docs/results.md).
  lr: 5e-5
  lr_end: 5e-5
  # A 5 s horizon, enough to see a gap close or the road edge come, and less return variance for
  # the critic to fit in a 30-minute run than 0.995's 10 s.
  gamma: 0.99
  epochs: 10
  loss:
    # Returns are hundreds: a 0.2 value clip would hold the critic to 0.2 per batch.
    clip_value: null
    # The squashed action's sampled entropy is lowest at the ends of the box, where the pedal
    # rests when braking or at full throttle; the Gaussian's entropy does not pull it back.
    entropy_estimate: gaussian
network:
  # The squared-error fit leaves the scale where it starts. PPO from the clone at std 0.37 took it from
  # 0.84 to 0.66 in 30 minutes (its noisy rollouts collide); at 0.08 it stayed at 0.80-0.88.
  log_std_init: -2.5
obs_norm:
  # Fitted on 64 random-action steps from the start, where all five nearest-vehicle rows are
  # present and "distance" (the fraction of the road driven) is under 0.1: a std floor of 1e-3
  # made an absent row -1000 and the road's end +55 once standardised.
  min_scale: 0.1
