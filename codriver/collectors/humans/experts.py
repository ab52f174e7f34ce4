"""The scripted experts ``expert(td)`` and which one drives each scenario (``scenario_expert``):
the env's autopilot (envs/autopilot.py, the thesis' RAVAI) on ``race`` and ``tor``, the traffic
expert (envs/lane_expert.py) on ``overtake`` and ``lane_change``.

An expert reads the env's own drive state (road, Frenet position, car, traffic), not the
observation, so it is bound to one env and must be called on the td of that env's current step,
which is how a policy is called in ``env.rollout`` and in a TorchRL ``Collector``.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from codriver.collectors.humans.base import Expert
from codriver.collectors.humans.simulated import AnyTrigger, StateTrigger
from codriver.envs.autopilot import RACE_EXPERTS, AutopilotParams, AutopilotPolicy
from codriver.envs.lane_expert import LaneExpert
from codriver.keys import ACTION, EXPERT_ACTION, INFO, OBSERVATION


class AutopilotExpert:
    """``expert(td) -> action [B, A]`` in the env's action layout (the td is left alone):
    pure-pursuit steering toward a point ahead on the centre line and the autopilot's speed band,
    capped by the corner speeds previewed ahead.

    Args:
        env: a ``DrivingEnv`` (or a TransformedEnv around one).
        params: the autopilot's gains and band; by default the TOR scenario's own autopilot, and
            for the race scenario the one its config's ``expert`` names in ``RACE_EXPERTS``
            (``RACE_EXPERT`` by default, race speeds on the centre line).
    """

    def __init__(self, env, params: AutopilotParams | None = None) -> None:
        base = getattr(env, "base_env", env)
        if params is None:
            own = getattr(base.scenario, "autopilot", None)
            params = RACE_EXPERTS[getattr(base.scenario.cfg, "expert", "autopilot")] if own is None else own.ap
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

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The autopilot's speed-band hysteresis (checkpointed with a run)."""
        return {"throttle_on": self.policy.throttle_on.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.policy.throttle_on = state["throttle_on"].to(self.policy.throttle_on.device)


SCENARIO_EXPERTS = {"race": AutopilotExpert, "tor": AutopilotExpert, "overtake": LaneExpert, "lane_change": LaneExpert}
"""The expert class of each scenario (built as ``cls(env)``, with the scenario's own parameters)."""


def scenario_expert(env) -> Expert:
    """The scripted expert of ``env``'s scenario (``SCENARIO_EXPERTS``), bound to ``env``."""
    name = getattr(env, "base_env", env).scenario.name
    if name not in SCENARIO_EXPERTS:
        raise ValueError(f"no scripted expert for scenario {name!r}; known: {sorted(SCENARIO_EXPERTS)}")
    return SCENARIO_EXPERTS[name](env)


class ExpertPolicy(TensorDictModuleBase):
    """A scripted expert as a TensorDict policy (``env.rollout``, ``record_demonstrations``): writes
    ``expert(td)`` into ``ACTION``.

    With ``noise_std`` > 0 it records as DART does (Laskey et al., "DART: Noise Injection for Robust
    Imitation Learning", 2017): the executed ``ACTION`` is the expert's plus Gaussian noise of that std
    in every action dimension, clipped to ``action_spec``'s box, and ``EXPERT_ACTION`` keeps the
    expert's own action as the label. The noise drives the car into the states a cloned policy's
    small errors lead to, and the labels show the expert's way back from them.
    """

    def __init__(self, expert: Expert, *, noise_std: float = 0.0, action_spec=None, seed: int = 0) -> None:
        super().__init__()
        if noise_std < 0 or (noise_std > 0 and action_spec is None):
            raise ValueError(f"ExpertPolicy: noise_std must be >= 0 and needs the action_spec; got {noise_std}")
        self.in_keys = [OBSERVATION]
        self.out_keys = [ACTION, EXPERT_ACTION] if noise_std > 0 else [ACTION]
        self.expert = expert
        self.noise_std = noise_std
        self.action_spec = action_spec
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.expert(tensordict)
        if self.noise_std == 0:
            return tensordict.set(ACTION, action)
        noise = torch.randn(action.shape, generator=self.generator).to(action) * self.noise_std
        low, high = (bound.to(action) for bound in (self.action_spec.space.low, self.action_spec.space.high))
        tensordict.set(EXPERT_ACTION, action)
        return tensordict.set(ACTION, torch.maximum(torch.minimum(action + noise, high), low))


class ExpertLabels(TensorDictModuleBase):
    """``policy`` drives and ``expert`` labels: writes ``policy``'s ``ACTION`` and the expert's own
    action in the same state into ``EXPERT_ACTION`` (DAgger's data: Ross, Gordon and Bagnell, 2011,
    the learner's state distribution with the expert's labels)."""

    def __init__(self, policy, expert: Expert) -> None:
        super().__init__()
        self.in_keys = list(policy.in_keys)
        self.out_keys = [*policy.out_keys, EXPERT_ACTION]
        self.policy = policy
        self.expert = expert

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        label = self.expert(tensordict)
        return self.policy(tensordict).set(EXPERT_ACTION, label)


def road_edge_trigger(env, *, max_track_position: float = 0.8, max_heading_error_rad: float = 0.5) -> AnyTrigger:
    """The simulated human's state rule for a codriver env (Hug-DRL's lateral-error trigger,
    PHIL-TD3's offset or heading rule): fires where the car is near the road
    edge, |("info", "track_position")| > max_track_position (1 = on the edge), or where its
    heading error is large, |angle| > max_heading_error_rad (the observation's Table A.4 "angle"
    column, which holds the heading error / pi)."""
    base = getattr(env, "base_env", env)
    names = base.observation_names()
    if "angle" not in names:
        raise ValueError(f"road_edge_trigger: the observation has no heading error column 'angle': {names}")
    return AnyTrigger(
        StateTrigger((INFO, "track_position"), max_track_position),
        StateTrigger(OBSERVATION, max_heading_error_rad / math.pi, column=names.index("angle")),
    )
