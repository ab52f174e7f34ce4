# A scripted human (collectors/humans/simulated.py): the scenario's expert (collectors/humans/experts.py:
# the autopilot on race and tor, the traffic expert on overtake and lane_change), taking
# control when the agent's action deviates from it by more than the threshold, after a 100 ms
# reaction delay (2 steps at 20 Hz), holding control for at least 5 steps, with action noise.
defaults:
  - /schema/human@_here_: simulated_human
  - _self_
trigger:
  threshold: 0.5
delay_steps: 2
release_steps: 5
noise_std: 0.05
