# Nobody guides the agent.
defaults:
  - no_human
  - _self_
