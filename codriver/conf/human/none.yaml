# Nobody guides the agent.
defaults:
  - /schema/human@_here_: no_human
  - _self_
