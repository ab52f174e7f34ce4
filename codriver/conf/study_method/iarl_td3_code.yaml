# @package _global_
# IA-RL in the form of the authors' released code (TD3IARL.py: no -Q term on guided rows), guided by
# the study's simulated participants.
defaults:
  - override /algo: iarl_td3
  - override /human: population
algo:
  loss:
    form: code
