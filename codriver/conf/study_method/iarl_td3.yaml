# @package _global_
# IA-RL: a fixed imitation weight on the guided steps, guided by the study's simulated participants.
defaults:
  - override /algo: iarl_td3
  - override /human: population
