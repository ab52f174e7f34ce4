# @package _global_
# Hug-DRL's Experiment A (Wu et al.) on the overtaking scenario, one command: the four methods in both
# forms of the guidance loss, the paper's (study_method=hug_td3, iarl_td3) and the released code's
# (hug_td3_code, iarl_td3_code), with HI-RL and vanilla TD3 once (hirl_td3, td3: their loss has no
# form, so one set of runs is the baseline of both), x 5 seeds as one multirun (30 jobs), every actor
# pre-initialised by supervised learning on the expert's demonstrations, the guided methods guided by
# the same population of simulated participants with the same budget of interventions per episode,
# the released script's hyper-parameters (+hparams=hug_drl_code); each job then evaluates its policy
# on the five test layouts (env.layout=test1 ... test5).
#   codriver-train +experiment=hug_drl_study                      # the study (study_scale=full)
#   codriver-train +experiment=hug_drl_study study_scale=small    # minutes per run
#   codriver-train +experiment=hug_drl_study hydra.sweeper.params.study_method=hug_td3,iarl_td3,hirl_td3,td3
#                                                                 # one form only (here the paper's)
#   codriver-eval hug-study multirun/<date>/<time>                # both forms side by side, and the figures
defaults:
  - /study_method: hug_td3
  - /hparams: hug_drl_code
  - _self_
  - /study_scale: full     # after _self_: the scale wins
  - override /env: overtake
  - override /hydra/launcher: joblib

env:
  layout: train
algo:
  pretrain:
    enabled: true
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      study_method: hug_td3,hug_td3_code,iarl_td3,iarl_td3_code,hirl_td3,td3
      seed: range(5)
  callbacks:
    test_layouts:
      _target_: codriver.eval.test_layouts.TestLayoutsCallback
      layouts: [test1, test2, test3, test4, test5]
