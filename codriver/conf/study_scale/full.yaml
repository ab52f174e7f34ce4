# @package _global_
# The study at Hug-DRL's scale: about 50 000 env steps per run (the released script's limit), one
# gradient step per env step, 64 slots of the batched env (64 participants' sessions side by side).
total_frames: 50_000
max_wall_s: null
collector:
  num_envs: 64
  steps_per_env: 16
algo:
  updates_per_batch: 1024
eval:
  every_frames: 5_120
  episodes: 8
  max_steps: 1000
hydra:
  callbacks:
    test_layouts:
      episodes: 16
