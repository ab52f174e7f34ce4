# torchrl MultiSyncCollector: num_workers processes, each with its own batched env of num_envs.
defaults:
  - /schema/collector@_here_: collector
  - _self_
kind: multi_sync
num_workers: 2
num_envs: 256
steps_per_env: 32
