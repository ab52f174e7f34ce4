# Behavioural cloning pre-training (take-over thesis §4.6): NLL of the expert's actions under the
# TanhNormal actor, on a demonstration set (algo.demonstrations.path) or on frames the scenario's
# expert records at start (the autopilot on race and tor, the traffic expert on overtake and lane_change).
defaults:
  - /schema/algo@_here_: bc_algo
  - _self_
name: bc
