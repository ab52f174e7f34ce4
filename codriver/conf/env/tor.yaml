# Take-over scenario (thesis 002): open road, autopilot, then a take-over request.
defaults:
  - /schema/env@_here_: tor_env
  - _self_
compile: true   # as in env/race.yaml
