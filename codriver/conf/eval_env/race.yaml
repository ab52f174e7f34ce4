# @package _global_
# Evaluation of a race run: a standing start at the start line of each held-out circuit, whatever
# the training starts were (env/race.yaml). codriver-eval applies the same overrides.
eval:
  env_overrides:
    random_start: false
    start_speed_mps: 0.0
    start_speed_min_mps: null
