# A person at a steering wheel with pedals in a live window (pip install "codriver[human]"):
# moving the wheel or pressing a pedal takes over (Hug-DRL's motion gate); paced to real time, the
# learner updates between frames, every step of the person streamed to demonstrations/ in the run.
defaults:
  - /schema/human@_here_: window_human
  - _self_
input: wheel
record: true
