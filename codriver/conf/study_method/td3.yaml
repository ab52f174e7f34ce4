# @package _global_
# Vanilla TD3: the same pre-initialised actor, no human guidance (the baseline of Hug-DRL).
defaults:
  - override /algo: td3
  - override /human: none
