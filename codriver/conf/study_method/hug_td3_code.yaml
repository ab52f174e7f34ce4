# @package _global_
# Hug-DRL in the form of the authors' released code (TD3HUG.py: target-critic advantage, no -Q term on
# guided rows, the weight's floor 3 omega^(2l)), guided by the study's simulated participants.
defaults:
  - override /algo: hug_td3
  - override /human: population
algo:
  loss:
    form: code
