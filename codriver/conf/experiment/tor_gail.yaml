# @package _global_
# The take-over thesis (§4.6.2-4.6.4): GAIL (strength 0.01, gradient penalty 10) + PPO with the extrinsic
# reward (1.0), ML-Agents' BC after every PPO update (strength 0.5 of the policy's learning rate, annealed
# over 50 000 env steps) and ML-Agents' PPO of the thesis (hparams/ml_agents_ppo.yaml), on the take-over
# scenario; demonstrations recorded by the autopilot unless algo.demonstrations.path names a saved set.
defaults:
  - /hparams: ml_agents_ppo
  - override /algo: gail_ppo
  - override /env: tor
algo:
  behavioral_cloning:
    strength: 0.5
    steps: 50_000
