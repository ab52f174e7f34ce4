# @package _global_
algo:
  epochs: 2
  batch_size: 256
  demonstrations:
    frames: 1024
