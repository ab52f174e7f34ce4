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
algo:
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
  log_std_init: -1.0  # std 0.37, as network=fast
obs_norm:
  # Fitted on 64 random-action steps from the start, where all five nearest-vehicle rows are
  # present and "distance" (the fraction of the road driven) is under 0.1: a std floor of 1e-3
  # made an absent row -1000 and the road's end +55 once standardised.
  min_scale: 0.1
