# Default for the 15-minute race target on 2 CPU cores: two 256-wide tanh layers per network.
defaults:
  - /schema/network@_here_: network
  - _self_
shared: []
actor: [256, 256]
critic: [256, 256]
activation: tanh
