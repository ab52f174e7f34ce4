# @package _global_
# TD3 on Hug-DRL's overtaking task (train layout); evaluate on the test layouts with
#   codriver-eval checkpoint=<run dir> env=overtake env.layout=test1   # ... test5
defaults:
  - override /algo: td3
  - override /env: overtake
