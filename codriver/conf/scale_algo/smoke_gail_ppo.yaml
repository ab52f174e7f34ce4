# @package _global_
algo:
  epochs: 2
  minibatch_size: 128
  discriminator_batch_size: 256
  discriminator_updates_per_batch: 1
  demonstrations:
    frames: 1024
