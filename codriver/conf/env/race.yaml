# Race scenario: closed procedural circuits (or a track CSV), laps, race paper (004) reward.
# Any field of the scenario config reaches make_env: env.<field>=<value> (see codriver.envs).
defaults:
  - race_env
  - _self_
