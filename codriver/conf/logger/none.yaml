# No file logging; the console progress bar stays.
defaults:
  - no_logger
  - _self_
