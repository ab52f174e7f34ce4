# One torchrl Collector stepping the batched env in this process: B envs x T steps per batch.
defaults:
  - /schema/collector@_here_: collector
  - _self_
kind: sync
num_envs: 256
steps_per_env: 64
