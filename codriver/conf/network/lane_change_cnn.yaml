# The lane-change paper drove from a 160 x 80 semantic camera image: its 500-300-100 tanh MLPs here sit
# behind a CNN over the env's bird's-eye occupancy grid (env.occupancy_grid=[rows, cols]).
defaults:
  - /schema/network@_here_: network
  - _self_
actor: [500, 300, 100]
critic: [500, 300, 100]
grid: ${oc.select:env.occupancy_grid,[]}
conv_channels: [16, 32, 32]
