"""DrivingEnv: the TorchRL ``EnvBase`` around a scenario's pure step and reset functions.

Wiring only: specs, action checks, per-slot seeding and episode counters, masked resets, and
packing the scenario's ``StepResult`` into TensorDicts. With ``compile_step=True`` the pure
functions (step, observe as ``Scenario.compiled_observe`` splits it and, where the scenario's
``compile_reset`` says so, reset rows) are wrapped by ``torch.compile`` (fullgraph); TorchRL's
bookkeeping stays outside.

Random numbers are counter-based (``rng.slot_uniform``): slot i of an env seeded s draws from
stream s + i, episode by episode, so a batch of B envs runs exactly like B batch-1 envs seeded
s, s + 1, ..., s + B - 1, and a reset draws the same road and start whatever else resets with it.
"""

from __future__ import annotations

import functools

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from codriver.compiling import compile_function
from codriver.envs.rng import slot_streams
from codriver.envs.scenarios import Scenario
from codriver.envs.sensors import LIDAR_INDUCTOR_OPTIONS
from codriver.keys import ACTION, DONE, EPISODE, INFO, OBSERVATION, REWARD, REWARD_TERMS, TERMINATED, TRUNCATED


def _compile(fn, options: dict | None = None, *, dynamic: bool | None):
    return compile_function(fn, options, dynamic=dynamic)


def _compile_rows(fn, options: dict | None = None):
    """``fn(stream, episode)`` compiled with only the row count (dim 0 of both) symbolic, so one
    graph serves any number of reset rows. ``dynamic=True`` made every size symbolic, the road
    bank's and the sensors' too, and tracing lane_change's reset (K = 20) took twice as long."""
    compiled = _compile(fn, dynamic=None, options=options)

    def call(stream, episode):
        torch._dynamo.maybe_mark_dynamic(stream, 0)
        torch._dynamo.maybe_mark_dynamic(episode, 0)
        return compiled(stream, episode)

    return call


class DrivingEnv(EnvBase):
    """B cars of one scenario, stepped as tensors (``batch_size=[B]``, any device).

    Output keys per step: ``observation`` [B, F] float32 (layout: ``observation_names()``),
    ``episode`` [B, 1] int64 (episodes started in the slot, from 0), ("reward_terms", name) [B, 1],
    ("info", name) [B, ...], ``reward``, ``done``, ``terminated``, ``truncated`` [B, 1].
    Actions: [B, A] in the scenario's layout (``action_names``); out-of-range values are clipped
    to the spec bounds, non-finite values raise naming the slots.

    Args:
        scenario: a ``Scenario`` (``codriver.envs.scenarios``; see ``make_env``).
        batch_size: B.
        seed: slot i draws from stream ``seed + i``.
        compile_step: ``torch.compile`` the scenario's step and observation functions, and its reset
            where ``scenario.compile_reset``.
    """

    def __init__(self, scenario: Scenario, *, batch_size: int, seed: int = 0, compile_step: bool = False):
        device = scenario.bank.device
        super().__init__(device=device, batch_size=torch.Size([batch_size]))
        self.scenario = scenario
        n, a = batch_size, len(scenario.action_names)
        self.observation_spec = Composite(
            {
                OBSERVATION: Unbounded(shape=(n, len(scenario.observation_names())), device=device),
                EPISODE: Unbounded(shape=(n, 1), dtype=torch.int64, device=device),
                REWARD_TERMS: Composite(
                    {name: Unbounded(shape=(n, 1), device=device) for name in scenario.default_weights},
                    shape=(n,),
                    device=device,
                ),
                INFO: Composite(
                    {
                        name: Unbounded(shape=(n, *shape), dtype=dtype, device=device)
                        for name, (shape, dtype) in scenario.info_shapes().items()
                    },
                    shape=(n,),
                    device=device,
                ),
            },
            shape=(n,),
            device=device,
        )
        self.action_spec = Bounded(
            low=scenario.action_low.expand(n, a), high=scenario.action_high.expand(n, a), shape=(n, a), device=device
        )
        self.reward_spec = Unbounded(shape=(n, 1), device=device)
        self.done_spec = Composite(
            {
                key: Categorical(2, shape=(n, 1), dtype=torch.bool, device=device)
                for key in (DONE, TERMINATED, TRUNCATED)
            },
            shape=(n,),
            device=device,
        )
        self._streams = slot_streams(seed, n, device)
        self._episode = torch.full((n,), -1, dtype=torch.int64, device=device)
        self._step_fn, self._observe_fn, self._reset_fn = scenario.step, scenario.observe, self._reset_rows
        if compile_step:
            self._step_fn = _compile(scenario.step, dynamic=False)
            self._observe_fn = scenario.compiled_observe(functools.partial(_compile, dynamic=False))
            if scenario.compile_reset:
                self._reset_fn = _compile_rows(self._reset_rows, options=LIDAR_INDUCTOR_OPTIONS)
        self._drive, self._task, obs, info = self._reset_rows(self._streams, self._episode)
        self._obs, self._info = obs, info

    # -- public helpers -------------------------------------------------------------------------
    @property
    def action_names(self) -> tuple[str, ...]:
        return self.scenario.action_names

    def observation_names(self) -> list[str]:
        return self.scenario.observation_names()

    def observation_layout(self) -> dict[str, slice]:
        return self.scenario.observation_layout()

    def raw_observation_mask(self) -> torch.Tensor:
        """[F] bool: observation columns to leave unstandardised (``Scenario.raw_observation_parts``)."""
        return self.scenario.raw_observation_mask()

    @property
    def drive_state(self):
        """The current ``DriveState`` [B] (car, road index, Frenet coordinates, progress)."""
        return self._drive

    @property
    def task_state(self):
        """The scenario's own state [B] (e.g. ``RaceState``, ``TorState``)."""
        return self._task

    def pure_step(self, drive, task, action: torch.Tensor):
        """One control step of the scenario's pure functions (compiled where the env was built with
        ``compile_step``), outside TorchRL's step path and without touching this env's state:
        ``(drive, task, observation)`` after ``action`` [B, A]."""
        with torch.no_grad():  # the graphs ``_step`` runs (grad mode is a guard of torch.compile)
            drive, task, _ = self._step_fn(drive, task, action)
            return drive, task, self._observe_fn(drive, task)

    def slot_state(self) -> dict[str, torch.Tensor]:
        """Copies of the per-slot random streams and episode counters: with them restored
        (``load_slot_state``), the next reset of every slot draws exactly what it would have drawn
        (counter-based RNG, ``codriver.envs.rng``)."""
        return {"streams": self._streams.clone(), "episode": self._episode.clone()}

    def load_slot_state(self, state: dict[str, torch.Tensor]) -> None:
        """Restore a ``slot_state``; a batch size other than this env's raises."""
        streams, episode = state["streams"], state["episode"]
        if streams.shape != self._streams.shape or episode.shape != self._episode.shape:
            raise ValueError(f"slot state of {episode.shape[0]} slots for an env of {self._episode.shape[0]}")
        self._streams, self._episode = streams.to(self.device).clone(), episode.to(self.device).clone()

    # -- EnvBase --------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self._streams = slot_streams(seed, self.batch_size[0], self.device)
            self._episode = torch.full_like(self._episode, -1)

    def _reset_rows(self, stream, episode):
        drive, task = self.scenario.reset(stream, episode)
        obs = self.scenario.observe(drive, task)
        return drive, task, obs, self.scenario.info(drive, task)

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        if tensordict is not None and "_reset" in tensordict.keys():
            rows = tensordict.get("_reset").reshape(n).nonzero().squeeze(-1)
        else:
            rows = torch.arange(n, device=self.device)
        episode = self._episode.index_put((rows,), self._episode[rows] + 1)
        with torch.no_grad():  # one compiled graph whatever the caller's grad mode (a guard of torch.compile)
            drive, task, obs, info = self._reset_fn(self._streams[rows], episode[rows])
        # Out of place: tensors handed out earlier (rollouts keep them) must not change. The other
        # way round, the episode counter goes out as a copy: TorchRL's collector zeroes the
        # tensors it holds (``Collector.reset``), which zeroed the counters and repeated draws.
        self._episode = episode
        self._drive, self._task = self._drive.clone(), self._task.clone()
        self._drive[rows], self._task[rows] = drive, task
        self._obs = self._obs.index_put((rows,), obs)
        self._info = {k: v.index_put((rows,), info[k]) for k, v in self._info.items()}
        zeros = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                OBSERVATION: self._obs,
                EPISODE: self._episode[:, None].clone(),
                REWARD_TERMS: {name: torch.zeros(n, 1, device=self.device) for name in self.scenario.default_weights},
                INFO: self._pack_info(self._info),
                DONE: zeros,
                TERMINATED: zeros.clone(),
                TRUNCATED: zeros.clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self._checked_action(tensordict.get(ACTION)).detach()
        with torch.no_grad():  # the simulator is not differentiated; see _reset
            self._drive, self._task, res = self._step_fn(self._drive, self._task, action)
            self._obs, self._info = self._observe_fn(self._drive, self._task), res.info
        terminated, truncated = res.terminated[:, None], res.truncated[:, None]
        return TensorDict(
            {
                OBSERVATION: self._obs,
                EPISODE: self._episode[:, None].clone(),
                REWARD: res.reward[:, None],
                REWARD_TERMS: {name: value[:, None] for name, value in res.terms.items()},
                INFO: self._pack_info(res.info),
                DONE: terminated | truncated,
                TERMINATED: terminated,
                TRUNCATED: truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    # -- internals ------------------------------------------------------------------------------
    def _checked_action(self, action: torch.Tensor) -> torch.Tensor:
        want = (self.batch_size[0], len(self.action_names))
        if action.shape != want:
            raise ValueError(
                f"action must have shape {list(want)} (batch, {'/'.join(self.action_names)}), got {list(action.shape)}"
            )
        finite = torch.isfinite(action).all(-1)
        if not bool(finite.all()):
            slots = (~finite).nonzero().squeeze(-1).tolist()
            raise ValueError(f"non-finite (NaN or inf) action in env slot(s) {slots}")
        return action.to(torch.float32)

    @staticmethod
    def _pack_info(info: dict) -> dict:
        return {k: v[:, None] if v.ndim == 1 else v for k, v in info.items()}
