# @package _global_
# PPO on the take-over scenario (closing-note result 4: positive-outcome rate, average speed).
defaults:
  - override /algo: ppo
  - override /env: tor
