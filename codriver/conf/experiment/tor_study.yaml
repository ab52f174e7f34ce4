# @package _global_
# One fold of the take-over study (take-over thesis §5.2.3): tor_gail trained on every participant's
# demonstrations under algo.demonstrations.path but the held-out one's. All twelve folds, in parallel:
#   codriver-eval tor-study tor_study/participants        # records the participants first
#   codriver-train -m +experiment=tor_study algo.demonstrations.held_out=P01,P02,P03,P04,P05,P06,P07,P08,P09,P10,P11,P12 hydra/launcher=joblib
#   codriver-eval tor-study tor_study/participants runs=multirun/<date>/<time>
# A stopped fold continues with resume=<its run dir>.
defaults:
  - tor_gail
algo:
  demonstrations:
    path: tor_study/participants
    held_out: P01
# A fold's budget is frames (the wall clock, train.yaml's max_wall_s, only guards it): 200,000 frames
# took 8 minutes of one core here on 100-150 m roads (docs/results.md).
total_frames: 200_000
