# @package _global_
# TD3 on the race scenario (closing-note result 3: frames and wall time to the first lap).
defaults:
  - override /algo: td3
  - override /env: race
env:  # the env result 3 was measured on: the paper's car without ABS, widths of 10-15 m, no hairpins
  vehicle_params:
    abs_on: 0.0
  circuit_width_m: [10.0, 15.0]
  circuit_hairpin_probability: 0.0
collector:
  num_envs: 64
  steps_per_env: 16
