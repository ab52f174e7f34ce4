# @package _global_
# TD3 on the race scenario (closing-note result 3: frames and wall time to the first lap).
defaults:
  - override /algo: td3
  - override /env: race
collector:
  num_envs: 64
  steps_per_env: 16
