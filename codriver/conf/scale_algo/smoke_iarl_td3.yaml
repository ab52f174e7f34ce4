# @package _global_
algo:
  init_random_frames: 512
  batch_size: 128
  buffer_size: 10_000
  updates_per_batch: 8
  exploration:
    annealing_frames: 2048
