# @package _global_
# HI-RL: TD3 on the executed actions, -10 reward at each intervention, guided by the study's simulated participants.
defaults:
  - override /algo: hirl_td3
  - override /human: population
