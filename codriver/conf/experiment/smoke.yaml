# @package _global_
# codriver-train +experiment=smoke: the default experiment (PPO, race) in seconds; combine with
# algo=<any> or env=tor. Writes run.mcap and checkpoints/ into the run directory.
defaults:
  - override /scale: smoke
seed: 0
