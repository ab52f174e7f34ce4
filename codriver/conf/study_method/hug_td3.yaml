# @package _global_
# Hug-DRL: Q-weighted imitation of the participants' guidance (eqs. 8-9), guided by the study's simulated participants.
defaults:
  - override /algo: hug_td3
  - override /human: population
