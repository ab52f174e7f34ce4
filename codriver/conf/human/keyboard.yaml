# A person at the keyboard in a live window (pip install "codriver[human]"): arrows / WASD drive,
# holding a key or pressing space takes over; the run is paced to real time, the learner updates
# between frames, and every step of the person is streamed to demonstrations/ in the run directory.
defaults:
  - /schema/human@_here_: window_human
  - _self_
input: keyboard
record: true
