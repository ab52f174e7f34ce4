"""Simulated participants of a human-guidance study: a competent driver (the scenario's expert)
with the imperfections of a person, one participant per env slot.

Each participant's traits are drawn once from a seed (``ParticipantRanges``): a reaction delay
(100-500 ms), steering noise, a steering bias, a probability of missing a situation that calls for
an intervention, a fatigue rate over the session, and a share of interventions in which the
guidance is wrong (the steering mirrored). Hug-DRL's 40 participants guided one training session
each; ``ParticipantPopulation`` gives every env slot one of ``num_participants`` such people.

A participant perceives with its reaction delay: at control step t it acts on what the triggers
and the expert said at step t - k (k = round(delay / dt)), so a delay shifts the guidance sequence
by exactly k steps. The intervention rule: a perceived trigger (``DeviationTrigger`` on the
agent's mean action, ``TimeToCollisionTrigger``, ...) starts an intervention unless the
participant misses the situation (then it stays missed until the trigger clears) or the episode's
budget of interventions is spent; control returns to the agent after ``release_steps`` perceived
steps without trigger, or once an intervention has lasted ``max_intervention_s`` (the participant
hands the car back and leaves that situation to the agent until its trigger clears). Fatigue grows
with the episodes of the session: noise and miss probability scale by (1 + fatigue_per_episode x episodes completed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import torch
from tensordict import TensorDictBase, tensorclass
from tensordict.utils import NestedKey

from codriver.collectors.humans.base import Expert, HumanSource, action_bounds
from codriver.collectors.humans.simulated import DeviationTrigger, Trigger
from codriver.keys import INFO


class TimeToCollisionTrigger:
    """Fires where the time to collision with the vehicle ahead is below ``limit_s``: td[key] <
    limit_s. ``key`` defaults to ``("info", "ttc_ahead")`` at the policy's input, which is the
    previous step's ``("next", "info", "ttc_ahead")`` moved to the root by TorchRL's step_mdp."""

    def __init__(self, limit_s: float, key: NestedKey = (INFO, "ttc_ahead")) -> None:
        if not limit_s > 0.0:
            raise ValueError(f"TimeToCollisionTrigger: limit_s must be > 0, got {limit_s}")
        self.limit_s = limit_s
        self.key = key

    def __call__(self, td: TensorDictBase, expert_action: torch.Tensor) -> torch.Tensor:
        ttc_s = td.get(self.key, None)
        if ttc_s is None:
            raise KeyError(
                f"TimeToCollisionTrigger: the td has no {self.key!r} (a traffic scenario's fact); "
                "on a scenario without traffic set human.ttc_limit_s=null"
            )
        return ttc_s.reshape(ttc_s.shape[0], -1).amin(dim=-1) < self.limit_s


@dataclass(frozen=True)
class ParticipantRanges:
    """Uniform (low, high) per participant for every trait."""

    reaction_delay_s: tuple[float, float] = (0.1, 0.5)
    steering_noise_std: tuple[float, float] = (0.0, 0.1)
    """Gaussian noise on the steering command, full-scale units."""
    steering_bias: tuple[float, float] = (-0.05, 0.05)
    """Constant offset added to the steering command, full-scale units."""
    miss_prob: tuple[float, float] = (0.0, 0.2)
    """Probability that a situation calling for an intervention goes unnoticed."""
    fatigue_per_episode: tuple[float, float] = (0.0, 0.01)
    """Relative growth of noise and miss probability per episode of the session."""
    wrong_share: tuple[float, float] = (0.0, 0.1)
    """Share of interventions whose steering is mirrored (the participant steers the wrong way)."""

    def __post_init__(self) -> None:
        for name, (low, high) in asdict(self).items():
            signed = name == "steering_bias"
            if not low <= high or (not signed and low < 0.0):
                rule = "low <= high" if signed else "0 <= low <= high"
                raise ValueError(f"ParticipantRanges.{name} must satisfy {rule}, got {(low, high)}")
        for name in ("miss_prob", "wrong_share"):
            if getattr(self, name)[1] > 1.0:
                raise ValueError(f"ParticipantRanges.{name} is a probability, got {getattr(self, name)}")


@tensorclass
class ParticipantTraits:
    """One row per simulated participant; all [N]."""

    reaction_delay_s: torch.Tensor
    steering_noise_std: torch.Tensor
    steering_bias: torch.Tensor
    miss_prob: torch.Tensor
    fatigue_per_episode: torch.Tensor
    wrong_share: torch.Tensor


def sample_participants(num: int, ranges: ParticipantRanges = ParticipantRanges(), seed: int = 0) -> ParticipantTraits:
    """``num`` participants drawn from ``ranges``; the same seed gives the same people."""
    if num < 1:
        raise ValueError(f"sample_participants: num must be >= 1, got {num}")
    generator = torch.Generator().manual_seed(seed)
    traits = {}
    for name, (low, high) in asdict(ranges).items():
        traits[name] = (low + (high - low) * torch.rand(num, generator=generator, dtype=torch.float64)).float()
    return ParticipantTraits(**traits, batch_size=[num])


class ParticipantPopulation(HumanSource):
    """Simulated participants guiding the agent, slot b driven by participant b % num_participants.

    Args:
        expert: the competent driver, ``expert(td) -> action [B, A]`` (the scenario's expert).
        step_s: the env's control period, s (turns reaction delays into steps).
        num_participants: N, drawn at construction from ``ranges`` and ``population_seed``.
        ranges: where the traits come from.
        deviation_threshold: a ``DeviationTrigger`` on the agent action ``judged`` ("mean": the
            policy without exploration noise; "executed"); None: no deviation rule.
        ttc_limit_s: a ``TimeToCollisionTrigger`` (risk rule); None: no risk rule.
        extra_triggers: further rules; the participant is called when any rule fires.
        release_steps: perceived steps without trigger after which control returns to the agent.
        max_intervention_s: longest intervention, s (None: as long as the trigger fires).
        budget_interventions: at most this many interventions started per episode (None: no cap).
        steer_index: the action column that holds steering (noise, bias and wrong guidance act on it).
        action_spec: unbatched Bounded spec the human's action is clipped to ([-1, 1] when None).
        population_seed: fixes the participants (the same people in every run of a study).
        seed: fixes the draws during the session (misses, wrong guidance, noise).
    """

    def __init__(
        self,
        expert: Expert,
        *,
        step_s: float,
        deviation_threshold: float | None = 0.5,
        judged: str = "mean",
        ttc_limit_s: float | None = 1.5,
        extra_triggers: Sequence[Trigger] = (),
        num_participants: int = 40,
        ranges: ParticipantRanges = ParticipantRanges(),
        release_steps: int = 5,
        max_intervention_s: float | None = None,
        budget_interventions: int | None = None,
        steer_index: int = 0,
        action_spec=None,
        population_seed: int = 0,
        seed: int = 0,
    ) -> None:
        super().__init__(seed=seed)
        triggers = list(extra_triggers)
        if deviation_threshold is not None:
            triggers.append(DeviationTrigger(deviation_threshold, judged))
        if ttc_limit_s is not None:
            triggers.append(TimeToCollisionTrigger(ttc_limit_s))
        if not triggers:
            raise ValueError(
                "ParticipantPopulation: no intervention rule (deviation_threshold and ttc_limit_s are None, "
                "extra_triggers is empty)"
            )
        if not step_s > 0.0:
            raise ValueError(f"ParticipantPopulation: step_s must be > 0, got {step_s}")
        if release_steps < 1:
            raise ValueError(f"ParticipantPopulation: release_steps must be >= 1, got {release_steps}")
        if max_intervention_s is not None and not max_intervention_s > 0.0:
            raise ValueError(f"ParticipantPopulation: max_intervention_s must be > 0, got {max_intervention_s}")
        if budget_interventions is not None and budget_interventions < 0:
            raise ValueError(f"ParticipantPopulation: budget_interventions must be >= 0, got {budget_interventions}")
        self.expert = expert
        self.triggers = triggers
        self.step_s = step_s
        self.ranges = ranges
        self.release_steps = release_steps
        self.max_intervention_steps = (
            None if max_intervention_s is None else max(1, math.floor(max_intervention_s / step_s + 0.5))
        )
        self.budget_interventions = budget_interventions
        self.steer_index = steer_index
        self.action_spec = action_spec
        self.population_seed = population_seed
        self.participants = sample_participants(num_participants, ranges, population_seed)
        self.action_dim = 0 if action_spec is None else int(action_spec.shape[-1])  # 0: sized on the first act
        self.history = math.floor(ranges.reaction_delay_s[1] / step_s + 0.5) + 1  # ring of perceived steps

    # -- per-slot traits and state --------------------------------------------------------------
    def _allocated(self) -> None:
        self.participants = self.participants.to(self.device)
        self.slot_participant = torch.arange(self.batch_size, device=self.device) % self.participants.batch_size[0]
        self.traits = self.participants[self.slot_participant]
        self.delay_steps = torch.floor(self.traits.reaction_delay_s / self.step_s + 0.5).long()  # [B]

    def _init_state(self, batch_size: int, device: torch.device) -> dict[str, torch.Tensor]:
        def zeros(dtype):
            return torch.zeros(batch_size, dtype=dtype, device=device)

        return {
            "seen_action": torch.zeros(batch_size, self.history, self.action_dim, device=device),
            "seen_fired": torch.zeros(batch_size, self.history, dtype=torch.bool, device=device),
            "elapsed_steps": zeros(torch.int64),
            "intervening": zeros(torch.bool),
            "missed": zeros(torch.bool),  # this situation went unnoticed; cleared when the trigger clears
            "wrong": zeros(torch.bool),  # this intervention's guidance is mirrored
            "clear_steps": zeros(torch.int64),
            "held_steps": zeros(torch.int64),  # of the current intervention
            "interventions": zeros(torch.int64),  # started this episode
            "episodes_done": zeros(torch.int64),  # of the session (fatigue)
        }

    def _reset(self, mask: torch.Tensor) -> None:
        state = self._state
        ended = mask & (state["elapsed_steps"] > 0)
        state["episodes_done"] = state["episodes_done"] + ended
        for name in ("elapsed_steps", "clear_steps", "held_steps", "interventions"):
            state[name] = torch.where(mask, 0, state[name])
        for name in ("intervening", "missed", "wrong"):
            state[name] = state[name] & ~mask
        state["seen_fired"] = state["seen_fired"] & ~mask.unsqueeze(-1)

    # -- one control step -----------------------------------------------------------------------
    def _act(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        state, b = self._state, self.batch_size
        expert_action = self.expert(td)
        fired = self.triggers[0](td, expert_action)
        for trigger in self.triggers[1:]:
            fired = fired | trigger(td, expert_action)
        if state["seen_action"].shape[-1] != expert_action.shape[-1]:
            state["seen_action"] = torch.zeros(b, self.history, expert_action.shape[-1], device=self.device)

        slots = torch.arange(b, device=self.device)
        elapsed = state["elapsed_steps"]
        state["seen_action"][slots, elapsed % self.history] = expert_action
        state["seen_fired"][slots, elapsed % self.history] = fired
        delayed = (elapsed - self.delay_steps) % self.history
        perceived = elapsed >= self.delay_steps
        seen_action = state["seen_action"][slots, delayed]
        seen_fired = state["seen_fired"][slots, delayed] & perceived

        fatigue = 1.0 + self.traits.fatigue_per_episode * state["episodes_done"]
        draws = torch.rand(2, b, generator=self.generator, device=self.device)
        missed = state["missed"] & seen_fired
        intervening = state["intervening"]
        clear_steps = torch.where(seen_fired, 0, state["clear_steps"] + 1)
        intervening = intervening & (clear_steps < self.release_steps)
        held_steps = torch.where(intervening, state["held_steps"], 0)
        if self.max_intervention_steps is not None:
            handed_back = intervening & (held_steps >= self.max_intervention_steps)
            intervening = intervening & ~handed_back
            missed = missed | (handed_back & seen_fired)
        wants = seen_fired & ~intervening & ~missed
        misses = wants & (draws[0] < (self.traits.miss_prob * fatigue).clamp(max=1.0))
        starts = wants & ~misses & self._within_budget(state["interventions"])
        wrong = torch.where(starts, draws[1] < self.traits.wrong_share, state["wrong"])
        intervening = intervening | starts
        clear_steps = torch.where(starts, 0, clear_steps)
        held_steps = torch.where(starts, 0, held_steps) + intervening

        state.update(
            elapsed_steps=elapsed + 1,
            intervening=intervening,
            missed=missed | misses,
            wrong=wrong & intervening,
            clear_steps=clear_steps,
            held_steps=held_steps,
            interventions=state["interventions"] + starts,
        )
        return self._human_action(seen_action, wrong, fatigue), intervening.unsqueeze(-1)

    def _human_action(self, seen_action: torch.Tensor, wrong: torch.Tensor, fatigue: torch.Tensor) -> torch.Tensor:
        """The perceived expert action with the participant's steering: mirrored where the guidance
        is wrong, plus bias and fatigue-scaled Gaussian noise, clipped to the action box."""
        action = seen_action.clone()
        steer = action[:, self.steer_index]
        steer = torch.where(wrong, -steer, steer)
        noise = torch.randn(steer.shape, generator=self.generator, device=self.device)
        noise_std = self.traits.steering_noise_std * fatigue
        action[:, self.steer_index] = steer + self.traits.steering_bias + noise_std * noise
        low, high = action_bounds(self.action_spec, self.device)
        return torch.clamp(action, low, high)

    def _within_budget(self, started: torch.Tensor) -> torch.Tensor:
        if self.budget_interventions is None:
            return torch.ones_like(started, dtype=torch.bool)
        return started < self.budget_interventions

    def interventions_started(self) -> torch.Tensor:
        """[B] interventions started in each slot's current episode."""
        return self._state["interventions"].clone()

    def describe(self) -> dict:
        """JSON-ready description of the population (for run metadata and reports)."""
        people = {name: value.tolist() for name, value in self.participants.cpu().to_dict().items()}
        return {"population_seed": self.population_seed, "ranges": asdict(self.ranges), "participants": people}
