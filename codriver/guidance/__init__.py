"""High-level gesture guidance (the gesture-guidance paper, Zhang, Hu & Lv): the driver's hints as world
points or a sketch, the risk field, traffic prediction, and an MPC that drives a traffic scenario under
them.

- ``gestures``: eqs. 1-2 (ground projection, car frame to world), the sketch's B-spline, the hint objects
  a pointing interface hands over (``AvoidObstacle``, ``Destination``, ``Trajectory``, ``SpeedUp``,
  ``SlowDown``, ``Stop``, ``LaneChange``);
- ``potentials``: Gaussian U_Neg, U_Traj and the destination pull;
- ``risk``: R = Rc + Rb (+ Rnc), eq. 7, at points and on a bird's-eye grid;
- ``quintic``: eq. 6's quintics and the 45 maneuver candidates;
- ``prediction``: constant velocity, and the GRU maneuver classifier over eq. 3's features;
- ``hints``: the standing hints per env slot; ``mpc``: eq. 8 by MPPI, ``GuidedController``;
- ``simulated``: scripted gestures with timing noise and pointing error;
- ``hands``: MediaPipe Hands landmarks to hints (fist, index point, open-hand sweep);
- ``hint_log``: every hint written down as it happens (``hints.jsonl``, ``/human/hint``);
- ``study``: guided vs manual driving beside the paper's Table I, and the controller's speed.
"""
