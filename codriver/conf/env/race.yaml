# Race scenario (race paper 004): closed track, laps, progress reward, termination penalties.
# Every RaceConfig field (codriver/envs/config.py) is a typed key: env.lidar_rays=9, env.track=<CSV>.
# track: null drives the procedural circuit bank; the evaluation draws from the held-out bank.
defaults:
  - /schema/env@_here_: race_env
  - _self_
track: null
