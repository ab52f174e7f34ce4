"""What each simulated participant did in a guided training session, like the per-person results of
Hug-DRL's 40 participants: per env slot, the steps, the steps the human drove, the interventions
started, the env reward (before any HI-RL penalty) and the episodes ended, summed over the session
and folded onto the participants by the population's slot map (slot b: participant b % N).

``OffPolicyTrainer`` adds every collected batch and writes ``<run dir>/participants.json`` at each
checkpoint (``write_participants``); ``codriver-eval hug-study`` reads it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from codriver.atomic import atomic_write

PARTICIPANTS_FILE = "participants.json"
TALLIES = ("steps", "human_steps", "interventions", "reward", "episodes")
"""Per slot (and per participant) sums over the session."""


class ParticipantTally:
    """Per-slot sums (float64, [B]) of ``TALLIES`` over the batches added so far."""

    def __init__(self) -> None:
        self.per_slot: dict[str, torch.Tensor] | None = None

    def add(self, *, reward: torch.Tensor, intervene: torch.Tensor, starts: torch.Tensor, done: torch.Tensor) -> None:
        """Add one batch: every entry [B, T, ...] with the env slots first (``reward`` the env's,
        ``intervene`` J, ``starts`` where an intervention starts, ``done`` where an episode ends)."""
        slots = reward.shape[0]
        for name, value in (("intervene", intervene), ("starts", starts), ("done", done)):
            if value.shape[0] != slots:
                raise ValueError(f"ParticipantTally.add: {name} has {value.shape[0]} slots, reward has {slots}")

        def per_slot(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(slots, -1).to(torch.float64).sum(-1).cpu()

        batch = {
            "steps": per_slot(torch.ones_like(reward)),
            "human_steps": per_slot(intervene),
            "interventions": per_slot(starts),
            "reward": per_slot(reward),
            "episodes": per_slot(done),
        }
        if self.per_slot is not None and self.per_slot["steps"].shape[0] != slots:
            earlier = self.per_slot["steps"].shape[0]
            raise ValueError(f"ParticipantTally.add: {slots} slots, the earlier batches had {earlier}")
        self.per_slot = batch if self.per_slot is None else {k: self.per_slot[k] + v for k, v in batch.items()}

    def per_participant(self, slot_participant: torch.Tensor, num_participants: int) -> dict[str, torch.Tensor]:
        """The sums folded onto the participants: {tally: [N]}, and ``slots`` [N], the slots each drove."""
        if self.per_slot is None:
            raise ValueError("ParticipantTally.per_participant: no batch was added")
        index = slot_participant.cpu().long()
        if index.shape != self.per_slot["steps"].shape:
            raise ValueError(
                f"ParticipantTally: slot_participant has shape {tuple(index.shape)}, the tally "
                f"{tuple(self.per_slot['steps'].shape)} slots"
            )
        zeros = torch.zeros(num_participants, dtype=torch.float64)
        folded = {name: zeros.index_add(0, index, value) for name, value in self.per_slot.items()}
        folded["slots"] = zeros.index_add(0, index, torch.ones_like(self.per_slot["steps"]))
        return folded

    def state_dict(self) -> dict[str, torch.Tensor] | None:
        return None if self.per_slot is None else {k: v.clone() for k, v in self.per_slot.items()}

    def load_state_dict(self, state: dict[str, torch.Tensor] | None) -> None:
        self.per_slot = None if state is None else {k: v.to(torch.float64).cpu() for k, v in state.items()}


def participant_rows(
    tally: ParticipantTally, slot_participant: torch.Tensor, traits: dict[str, list[float]]
) -> list[dict[str, float]]:
    """One JSON-ready row per participant: ``id``, its traits (``traits``: {trait: [N]}), ``slots``
    and the ``TALLIES``."""
    num = len(next(iter(traits.values())))
    folded = tally.per_participant(slot_participant, num)
    return [
        {"id": p, **{name: values[p] for name, values in traits.items()}, **{k: float(v[p]) for k, v in folded.items()}}
        for p in range(num)
    ]


def write_participants(path: str | os.PathLike, rows: list[dict[str, float]], *, frames: int, population: dict) -> Path:
    """``participants.json``: the training frames, the population's description (seed, trait ranges)
    and the per-participant ``rows``; written atomically."""
    path = Path(path)
    record = {
        "frames": frames,
        "population_seed": population.get("population_seed"),
        "ranges": population.get("ranges"),
        "participants": rows,
    }
    with atomic_write(path) as f:
        f.write((json.dumps(record, indent=1) + "\n").encode())
    return path


__all__ = ["PARTICIPANTS_FILE", "TALLIES", "ParticipantTally", "participant_rows", "write_participants"]
