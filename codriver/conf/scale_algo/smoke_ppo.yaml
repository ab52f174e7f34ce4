# @package _global_
algo:
  epochs: 2
  minibatch_size: 128
