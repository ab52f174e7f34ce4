# No file logging; the console progress bar stays.
defaults:
  - /schema/logger@_here_: no_logger
  - _self_
