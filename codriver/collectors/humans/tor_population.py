"""The take-over study's synthetic participants and the protocol they drive (take-over thesis §5.1-5.5).

Twelve participants (the thesis' count), each a ``HumanPopulation`` driver with its own log-normal
take-over time, preferred speed, steering gain and noise, drawn from a seed; their median reaction
times are scaled so that the population's mean take-over time is the thesis' human mean (1.60 s,
§5.5.3; a log-normal's mean is median * exp(sigma^2 / 2)). Participant 2 is an outlier on purpose, as
the thesis' driver 2 was (the slowest and the most often off the road, §5.5.1-5.5.2): slower, later,
noisier and with a weak steering gain.

The protocol: each participant drives 45-75 TOR situations (§5.5: 900 in all), one per env slot:
the road segment and the TOR position are the env's draws for that slot and seed
(``codriver.envs.rng.slot_uniform``), and the autopilot drives until the request whoever drives
after it, so replaying ``Situations`` with another driver (a model) gives the same road and the same
TOR position; all participants share one batched env, each driving their own slots (one env step
serves them all). ``drive_situations`` runs a driver through them and returns the rollout of each slot's
first episode; ``tor_records`` reads the thesis' TOR manager record from it (outcome, reaction time
and method, average speed, road id, TOR position).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from codriver.collectors.demonstrations import save_demonstrations
from codriver.collectors.guidance import HumanGuidance, NeutralPolicy
from codriver.collectors.humans.experts import AutopilotExpert
from codriver.collectors.humans.population import DriverParams, HumanPopulation, PopulationRanges, sample_drivers
from codriver.envs import OUTCOMES, make_env
from codriver.envs.rng import slot_streams
from codriver.eval.metrics import evaluate, first_episode_mask
from codriver.keys import INFO, NEXT

STUDY_PARTICIPANTS = 12
THESIS_MEAN_REACTION_S = 1.60
"""§5.5.3: the human drivers' mean take-over time (1.6025 s)."""
SITUATIONS_PER_PARTICIPANT = (45, 75)
"""§5.5 / issue text: 45-75 TORs per participant, 900 in all."""
OUTLIER = 1
"""Index of the outlier participant (participant 2, as in the thesis)."""
MAX_STEPS = 2400
"""Steps a situation may take (120 s at 20 Hz, the scenario's time limit)."""
RECORD_FIELDS = ("outcome", "reaction_time", "reaction_method", "average_speed", "road_id", "tor_position")


def participant_id(index: int) -> str:
    """``P01`` ... ``P12``: the id stored with the participant's demonstrations."""
    return f"P{index + 1:02d}"


def study_participants(
    num: int = STUDY_PARTICIPANTS, seed: int = 0, ranges: PopulationRanges | None = None
) -> DriverParams:
    """``num`` participants from ``ranges`` (default ``PopulationRanges()``) with mean take-over time 1.60 s,
    participant 2 an outlier."""
    ranges = PopulationRanges() if ranges is None else ranges
    drivers = sample_drivers(num, ranges, seed)
    lognormal_mean = drivers.reaction_median_s * math.exp(ranges.reaction_log_sigma**2 / 2)
    if num > OUTLIER:
        low_speed, _ = ranges.preferred_speed_mps
        drivers.preferred_speed_mps[OUTLIER] = 0.8 * low_speed
        drivers.steering_gain[OUTLIER] = 0.45
        drivers.noise_std[OUTLIER] = 3.0 * ranges.noise_std[1]
        drivers.reaction_median_s[OUTLIER] = 1.6 * drivers.reaction_median_s.median()
        lognormal_mean = drivers.reaction_median_s * math.exp(ranges.reaction_log_sigma**2 / 2)
    drivers.reaction_median_s *= THESIS_MEAN_REACTION_S / lognormal_mean.mean()
    return drivers


@dataclass(frozen=True)
class Situations:
    """Every participant's TOR situations in one batched TOR env: participant k drives the slots
    ``counts[0] + ... + counts[k - 1]`` onwards, ``counts[k]`` of them; slot b's road and TOR position
    are the env's draws for slot b under ``env_seed``, whoever drives."""

    counts: tuple[int, ...]
    env_seed: int
    env_overrides: tuple[tuple[str, object], ...] = ()

    @property
    def total(self) -> int:
        return sum(self.counts)

    def slots(self, index: int) -> slice:
        start = sum(self.counts[:index])
        return slice(start, start + self.counts[index])

    def slot_participant(self) -> torch.Tensor:
        """[B] int64: the participant index of every slot."""
        return torch.repeat_interleave(torch.arange(len(self.counts)), torch.tensor(self.counts))

    def env(self, batch_size: int | None = None, **overrides) -> EnvBase:
        """The TOR env of the situations: every slot (default), or ``batch_size`` slots for
        ``drive_situations(..., slots=...)``."""
        batch_size = self.total if batch_size is None else batch_size
        return make_env("tor", batch_size=batch_size, seed=self.env_seed, **{**dict(self.env_overrides), **overrides})


def study_situations(
    num: int = STUDY_PARTICIPANTS,
    seed: int = 0,
    per_participant: tuple[int, int] = SITUATIONS_PER_PARTICIPANT,
    **env_overrides,
) -> Situations:
    """``num`` participants with a uniform integer count of situations in ``per_participant`` each."""
    low, high = per_participant
    if not 1 <= low <= high:
        raise ValueError(f"study_situations: per_participant must satisfy 1 <= low <= high, got {per_participant}")
    generator = torch.Generator().manual_seed(seed)
    counts = torch.randint(low, high + 1, (num,), generator=generator).tolist()
    return Situations(tuple(counts), env_seed=10_000 + seed, env_overrides=tuple(sorted(env_overrides.items())))


class StudyParticipants(HumanPopulation):
    """The participants of ``drivers``, each driving their own slots of ``situations``."""

    def __init__(self, env: EnvBase, drivers: DriverParams, situations: Situations, *, seed: int, **kwargs):
        base = getattr(env, "base_env", env)
        super().__init__(
            AutopilotExpert(env).path_follower,
            base.scenario.cfg.action_layout,
            num_drivers=drivers.batch_size[0],
            seed=seed,
            **kwargs,
        )
        if drivers.batch_size[0] != len(situations.counts):
            raise ValueError(
                f"StudyParticipants: {drivers.batch_size[0]} drivers but situations for {len(situations.counts)}"
            )
        self.drivers = drivers.clone()
        self.situations = situations

    def _allocated(self) -> None:
        if self.batch_size != self.situations.total:
            raise ValueError(
                f"StudyParticipants: the env has {self.batch_size} slots, the situations {self.situations.total}"
            )
        self.drivers = self.drivers.to(self.device)
        self.slot_driver = self.situations.slot_participant().to(self.device)
        self.slot_params = self.drivers[self.slot_driver]


def participants_policy(env: EnvBase, drivers: DriverParams, situations: Situations, *, seed: int, **kwargs):
    """Every participant driving their slots of ``env`` alone, J marking where they have control."""
    human = StudyParticipants(env, drivers, situations, seed=seed, **kwargs)
    return HumanGuidance(NeutralPolicy(env.action_spec_unbatched), human)


def drive_situations(
    policy, situations: Situations, env: EnvBase | None = None, slots: torch.Tensor | None = None
) -> TensorDictBase:
    """The rollout [B, T] of ``policy`` through ``situations`` (each slot's first episode is valid).

    With ``slots`` ([B] slot indices), row b of ``env`` (``situations.env(batch_size=B)``) drives
    situation ``slots[b]``: its random stream is that slot's (counter-based draws,
    ``codriver.envs.rng``), so a subset of the situations replays exactly."""
    env = situations.env() if env is None else env
    if slots is None:
        rollout, _ = evaluate(policy, env, MAX_STEPS, seed=situations.env_seed)
        return rollout
    base = getattr(env, "base_env", env)
    slots = torch.as_tensor(slots, dtype=torch.int64)
    if slots.shape != (base.batch_size[0],) or not ((slots >= 0) & (slots < situations.total)).all():
        raise ValueError(
            f"drive_situations: slots must be [{base.batch_size[0]}] slot indices below {situations.total}, "
            f"got {slots.tolist()}"
        )
    streams = slot_streams(situations.env_seed, situations.total, base.device)[slots.to(base.device)]
    base.load_slot_state({"streams": streams, "episode": torch.full_like(streams, -1)})
    rollout, _ = evaluate(policy, env, MAX_STEPS, seed=None)
    return rollout


def tor_records(rollout: TensorDictBase) -> dict[str, torch.Tensor]:
    """The TOR manager record [B] of each slot's first episode: ``RECORD_FIELDS`` and ``positive``
    (the car reached the segment end on the road, §5.5.1)."""
    valid = first_episode_mask(rollout)
    last = (valid.sum(-1) - 1).clamp_min(0)
    rows = torch.arange(rollout.shape[0])
    info = rollout.get((NEXT, INFO))
    records = {name: info.get(name)[rows, last, 0] for name in RECORD_FIELDS}
    records["positive"] = records["outcome"] == OUTCOMES.index("reached_end")
    return records


def post_tor_frames(rollout: TensorDictBase) -> TensorDictBase:
    """[N] frames of the first episodes from the TOR on: what the thesis recorded as demonstrations."""
    valid = first_episode_mask(rollout) & rollout.get((INFO, "tor_issued")).squeeze(-1)
    return rollout[valid]


def describe_situations(situations: Situations) -> dict:
    """JSON-ready ``situations`` (what ``codriver-eval tor-study`` reads back)."""
    return {**asdict(situations), "env_overrides": dict(situations.env_overrides)}


def describe_participant(drivers: DriverParams, index: int, situations: Situations) -> dict:
    """JSON-ready metadata of a participant: id, parameters, their situations' slots."""
    params = {name: float(value[index]) for name, value in drivers.to_dict().items()}
    slots = situations.slots(index)
    return {
        "participant": participant_id(index),
        "params": params,
        "situations": describe_situations(situations),
        "slots": [slots.start, slots.stop],
    }


def record_study_participants(
    directory: str | Path, drivers: DriverParams, situations: Situations, *, seed: int = 0, overwrite: bool = False
) -> dict[str, dict[str, torch.Tensor]]:
    """Drive every participant through their situations and store, per participant, the post-TOR
    frames as a demonstration set ``<directory>/<id>`` (``driver`` = the participant id, the TOR
    records of every situation in the metadata's ``tor_records``). Returns the records by id."""
    env = situations.env()
    rollout = drive_situations(participants_policy(env, drivers, situations, seed=seed), situations, env)
    records = tor_records(rollout)
    by_participant = {}
    for index in range(len(situations.counts)):
        slots, pid = situations.slots(index), participant_id(index)
        own = {name: value[slots] for name, value in records.items()}
        metadata = {
            "driver": pid,
            "scenario": "tor",
            **describe_participant(drivers, index, situations),
            "tor_records": {name: value.tolist() for name, value in own.items()},
        }
        save_demonstrations(post_tor_frames(rollout[slots]), Path(directory) / pid, metadata, overwrite=overwrite)
        by_participant[pid] = own
    return by_participant
