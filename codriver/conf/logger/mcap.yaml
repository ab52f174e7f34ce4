# MCAP file run.mcap in the Hydra run directory (scalars, config, git revision, eval scenes).
defaults:
  - /schema/logger@_here_: mcap_logger
  - _self_
