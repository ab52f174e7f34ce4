"""Per-participant tallies of a guided session: per-slot sums of hand-made batches, folded onto the
participants by the population's slot map (slot b: participant b % N)."""

import json

import pytest
import torch

from codriver.eval.participant_tally import ParticipantTally, participant_rows, write_participants


def _column(*rows):
    return torch.tensor(rows, dtype=torch.float32).unsqueeze(-1)  # [B, T, 1]


def _tally():
    tally = ParticipantTally()
    # 3 slots x 2 steps, then 3 slots x 1 step
    tally.add(
        reward=_column([1.0, 2.0], [0.5, 0.5], [-1.0, 3.0]),
        intervene=_column([1, 1], [0, 1], [0, 0]).bool(),
        starts=_column([1, 0], [0, 1], [0, 0]).bool(),
        done=_column([0, 1], [0, 0], [0, 0]).bool(),
    )
    tally.add(
        reward=_column([4.0], [1.0], [2.0]),
        intervene=_column([0], [1], [1]).bool(),
        starts=_column([0], [0], [1]).bool(),
        done=_column([0], [1], [1]).bool(),
    )
    return tally


def test_the_slot_sums_fold_onto_the_participants():
    tally = _tally()
    assert tally.per_slot["steps"].tolist() == [3, 3, 3]
    assert tally.per_slot["human_steps"].tolist() == [2, 2, 1]
    assert tally.per_slot["reward"].tolist() == [7.0, 2.0, 4.0]
    folded = tally.per_participant(torch.tensor([0, 1, 0]), 2)  # 3 slots, N = 2
    assert folded["slots"].tolist() == [2, 1]
    assert folded["steps"].tolist() == [6, 3]
    assert folded["human_steps"].tolist() == [3, 2]
    assert folded["interventions"].tolist() == [2, 1]
    assert folded["reward"].tolist() == [11.0, 2.0]
    assert folded["episodes"].tolist() == [2, 1]


def test_the_tally_survives_its_state_dict_and_rejects_other_slot_counts():
    tally = _tally()
    again = ParticipantTally()
    again.load_state_dict(tally.state_dict())
    assert all(torch.equal(again.per_slot[k], v) for k, v in tally.per_slot.items())
    with pytest.raises(ValueError, match="4 slots, the earlier batches had 3"):
        tally.add(reward=torch.zeros(4, 1, 1), intervene=torch.zeros(4, 1, 1), starts=torch.zeros(4, 1, 1),
                  done=torch.zeros(4, 1, 1))  # fmt: skip
    with pytest.raises(ValueError, match="slot_participant has shape"):
        tally.per_participant(torch.tensor([0, 1]), 2)
    with pytest.raises(ValueError, match="no batch"):
        ParticipantTally().per_participant(torch.tensor([0]), 1)


def test_the_rows_carry_the_traits_and_are_written_as_json(tmp_path):
    traits = {"reaction_delay_s": [0.1, 0.4], "miss_prob": [0.0, 0.2]}
    rows = participant_rows(_tally(), torch.tensor([0, 1, 0]), traits)
    assert rows[1] == {"id": 1, "reaction_delay_s": 0.4, "miss_prob": 0.2, "slots": 1.0, "steps": 3.0,
                       "human_steps": 2.0, "interventions": 1.0, "reward": 2.0, "episodes": 1.0}  # fmt: skip
    path = write_participants(tmp_path / "participants.json", rows, frames=9, population={"population_seed": 7})
    record = json.loads(path.read_text())
    assert record["frames"] == 9 and record["population_seed"] == 7 and record["participants"] == rows
