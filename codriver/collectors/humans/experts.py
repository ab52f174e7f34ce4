"""The env's autopilot (envs/autopilot.py, the thesis' RAVAI) as a scripted expert ``expert(td)``.

The autopilot reads the env's own drive state (road, Frenet position, car), not the observation,
so the expert is bound to one env and must be called on the td of that env's current step, which
is how a policy is called in ``env.rollout`` and in a TorchRL ``Collector``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from codriver.envs.autopilot import RACE_EXPERT, AutopilotParams, AutopilotPolicy
from codriver.keys import ACTION


class AutopilotExpert:
    """``expert(td) -> action [B, A]`` in the env's action layout (the td is left alone):
    pure-pursuit steering toward a point ahead on the centre line and the autopilot's speed band,
    capped by the corner speeds previewed ahead.

    Args:
        env: a ``DrivingEnv`` (or a TransformedEnv around one).
        params: the autopilot's gains and band; by default the TOR scenario's own autopilot, and
            ``RACE_EXPERT`` (race speeds) for the race scenario.
    """

    def __init__(self, env, params: AutopilotParams | None = None) -> None:
        base = getattr(env, "base_env", env)
        if params is None:
            own = getattr(base.scenario, "autopilot", None)
            params = RACE_EXPERT if own is None else own.ap
        self.env = base
        self.policy = AutopilotPolicy(base, params)

    def __call__(self, td: TensorDictBase) -> torch.Tensor:
        return self.policy(TensorDict({}, batch_size=td.batch_size, device=td.device)).get(ACTION)

    def path_follower(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """(steer_cmd [B] of the pure pursuit, speed_limit_mps [B] of the corners ahead), for
        drivers that follow the path with their own gains and speeds (``HumanPopulation``)."""
        drive, autopilot = self.env.drive_state, self.policy.autopilot
        steer, _, _, _ = autopilot(drive.road_idx, drive.vertex_idx, drive.s_m, drive.vehicle, self.policy.throttle_on)
        return steer, autopilot.speed_limit_ahead(drive.road_idx, drive.vertex_idx)
