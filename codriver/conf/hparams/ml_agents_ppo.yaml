# @package _global_
# The take-over thesis' PPO in ML-Agents (§4.6.4): batch_size 2024, buffer_size 20240 (frames per
# update: 40 envs x 506 steps), learning_rate 3e-4 with the linear schedule (ML-Agents anneals to 1e-10,
# here to 0), beta (entropy) 0.005, epsilon 0.2, lambd 0.95, num_epoch 3, gamma 0.99, normalize true,
# 3 x 512 hidden units for the policy and the value network (ML-Agents' Swish activation = SiLU).
# ML-Agents also anneals beta and epsilon with the learning rate; here they stay constant.
algo:
  gamma: 0.99
  gae_lambda: 0.95
  epochs: 3
  minibatch_size: 2024
  lr: 3e-4
  lr_end: 0.0
  loss:
    entropy_coeff: 0.005
    clip_epsilon: 0.2
collector:
  num_envs: 40
  steps_per_env: 506
network:
  shared: []
  actor: [512, 512, 512]
  critic: [512, 512, 512]
  activation: silu
obs_norm:
  enabled: true
