"""Simulated participants: reaction delay as an exact shift, misses, wrong guidance, bias, noise and
fatigue, the intervention budget, the time-to-collision rule and the seeded population."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from codriver.collectors.humans.participants import (
    ParticipantPopulation,
    ParticipantRanges,
    TimeToCollisionTrigger,
    sample_participants,
)
from codriver.keys import INFO

STEP_S = 0.05
NO_RULES = dict(deviation_threshold=None, ttc_limit_s=None)
SPEC = Bounded(-torch.ones(2) * 100, torch.ones(2) * 100, shape=(2,))  # wide box: nothing clipped


def fixed(**traits):
    """Ranges that give every participant exactly ``traits`` (others: a perfect driver, no delay)."""
    perfect = dict(
        reaction_delay_s=0.0,
        steering_noise_std=0.0,
        steering_bias=0.0,
        miss_prob=0.0,
        fatigue_per_episode=0.0,
        wrong_share=0.0,
    )
    return ParticipantRanges(**{name: (value, value) for name, value in {**perfect, **traits}.items()})


class StepExpert:
    """Steers t (the step counter) at step t, pedal 0.5: a sequence whose shift is visible."""

    def __init__(self):
        self.t = 0

    def __call__(self, td):
        out = torch.tensor([[float(self.t), 0.5]]).expand(td.batch_size[0], 2).clone()
        self.t += 1
        return out


def always(td, expert_action):
    return torch.ones(td.batch_size[0], dtype=torch.bool)


def danger_trigger(td, expert_action):
    return td.get("danger").reshape(-1)


def run(human, danger):
    """danger [T, B] bool fed step by step; returns J [T, B] and the human's actions [T, B, 2]."""
    js, actions = [], []
    for step in danger:
        action, j = human.act(TensorDict({"danger": step}, [step.shape[0]]))
        js.append(j.squeeze(-1))
        actions.append(action)
    return torch.stack(js), torch.stack(actions)


@pytest.mark.parametrize("delay_s, k", [(0.1, 2), (0.25, 5), (0.5, 10)])
def test_reaction_delay_shifts_the_guidance_by_exactly_k_steps(delay_s, k):
    human = ParticipantPopulation(
        StepExpert(),
        extra_triggers=[always],
        **NO_RULES,
        step_s=STEP_S,
        num_participants=1,
        ranges=fixed(reaction_delay_s=delay_s),
        action_spec=SPEC,
    )
    j, actions = run(human, torch.ones(20, 1, dtype=torch.bool))
    assert j[:k].sum() == 0 and j[k:].all()  # the first k steps the participant has not yet seen the trigger
    assert torch.equal(actions[k:, 0, 0], torch.arange(20 - k, dtype=torch.float32))  # steering of step t - k
    assert torch.equal(actions[k:, 0, 1], torch.full((20 - k,), 0.5))


def test_budget_caps_interventions_per_episode_and_resets_with_the_episode():
    human = ParticipantPopulation(
        StepExpert(),
        extra_triggers=[danger_trigger],
        **NO_RULES,
        step_s=STEP_S,
        num_participants=1,
        ranges=fixed(),
        release_steps=1,
        budget_interventions=2,
        action_spec=SPEC,
    )
    danger = torch.tensor([1, 0, 1, 0, 1, 0, 1, 0], dtype=torch.bool).unsqueeze(-1)  # four situations
    j, _ = run(human, danger)
    assert j.squeeze(-1).tolist() == [True, False, True, False, False, False, False, False]
    assert int(human.interventions_started()) == 2
    human.reset(torch.ones(1, dtype=torch.bool))
    j, _ = run(human, danger)
    assert j.squeeze(-1).tolist()[:3] == [True, False, True]


def test_control_returns_after_release_steps_without_trigger():
    human = ParticipantPopulation(
        StepExpert(),
        extra_triggers=[danger_trigger],
        **NO_RULES,
        step_s=STEP_S,
        num_participants=1,
        ranges=fixed(),
        release_steps=3,
        action_spec=SPEC,
    )
    danger = torch.tensor([1, 0, 0, 0, 0], dtype=torch.bool).unsqueeze(-1)
    j, _ = run(human, danger)
    assert j.squeeze(-1).tolist() == [True, True, True, False, False]  # released on the 3rd clear step


def test_an_intervention_ends_after_max_intervention_s_and_the_situation_stays_with_the_agent():
    human = ParticipantPopulation(
        StepExpert(),
        extra_triggers=[danger_trigger],
        **NO_RULES,
        step_s=STEP_S,
        num_participants=1,
        ranges=fixed(),
        release_steps=2,
        max_intervention_s=3 * STEP_S,
        action_spec=SPEC,
    )
    danger = torch.tensor([1, 1, 1, 1, 1, 1, 0, 1, 1], dtype=torch.bool).unsqueeze(-1)
    j, _ = run(human, danger)
    # three steps held, handed back while the trigger still fires, taken again once it cleared and fired
    assert j.squeeze(-1).tolist() == [True, True, True, False, False, False, False, True, True]
    assert int(human.interventions_started()) == 2


def test_a_missed_situation_stays_missed_until_the_trigger_clears():
    human = ParticipantPopulation(
        StepExpert(),
        extra_triggers=[danger_trigger],
        **NO_RULES,
        step_s=STEP_S,
        num_participants=1,
        ranges=fixed(miss_prob=1.0),
        action_spec=SPEC,
    )
    j, _ = run(human, torch.ones(6, 1, dtype=torch.bool))
    assert not j.any()
    assert human._state["missed"].all()


def test_wrong_guidance_mirrors_the_steering_and_bias_offsets_it():
    human = ParticipantPopulation(
        lambda td: torch.tensor([[0.3, 0.5]]),
        extra_triggers=[always],
        **NO_RULES,
        step_s=STEP_S,
        num_participants=1,
        ranges=fixed(wrong_share=1.0, steering_bias=0.05),
        action_spec=SPEC,
    )
    _, actions = run(human, torch.ones(3, 1, dtype=torch.bool))
    assert torch.allclose(actions[:, 0, 0], torch.full((3,), -0.3 + 0.05))
    assert torch.allclose(actions[:, 0, 1], torch.full((3,), 0.5))  # the pedal is not mirrored


def test_fatigue_scales_the_steering_noise_with_the_episodes_of_the_session():
    torch.manual_seed(0)
    batch, episodes = 4000, 10
    human = ParticipantPopulation(
        lambda td: torch.zeros(td.batch_size[0], 2),
        extra_triggers=[always],
        **NO_RULES,
        step_s=STEP_S,
        num_participants=1,
        ranges=fixed(steering_noise_std=0.1, fatigue_per_episode=0.1),
        action_spec=SPEC,
        seed=3,
    )
    run(human, torch.ones(1, batch, dtype=torch.bool))
    fresh = run(human, torch.ones(1, batch, dtype=torch.bool))[1][0, :, 0].std()
    for _ in range(episodes):
        human.reset(torch.ones(batch, dtype=torch.bool))
        run(human, torch.ones(1, batch, dtype=torch.bool))
    tired = run(human, torch.ones(1, batch, dtype=torch.bool))[1][0, :, 0].std()
    assert abs(float(fresh) - 0.1) < 0.01  # 1 + 0.1 * 0 episodes
    assert abs(float(tired) - 0.1 * (1 + 0.1 * episodes)) < 0.02  # 1 + 0.1 * 10 episodes: doubled


def test_time_to_collision_trigger_fires_below_the_limit():
    td = TensorDict({INFO: {"ttc_ahead": torch.tensor([[0.5], [2.9], [3.0], [40.0]])}}, [4])
    assert TimeToCollisionTrigger(3.0)(td, torch.zeros(4, 2)).tolist() == [True, True, False, False]
    with pytest.raises(ValueError, match="limit_s"):
        TimeToCollisionTrigger(0.0)


def test_population_is_seeded_within_its_ranges_and_slots_cycle_through_it():
    ranges = ParticipantRanges()
    a, b = sample_participants(40, ranges, seed=7), sample_participants(40, ranges, seed=7)
    assert torch.equal(a.reaction_delay_s, b.reaction_delay_s)
    assert not torch.equal(a.reaction_delay_s, sample_participants(40, ranges, seed=8).reaction_delay_s)
    assert a.reaction_delay_s.min() >= 0.1 and a.reaction_delay_s.max() <= 0.5
    assert a.steering_bias.min() >= -0.05 and a.steering_bias.max() <= 0.05
    human = ParticipantPopulation(
        StepExpert(), extra_triggers=[always], **NO_RULES, step_s=STEP_S, num_participants=3, action_spec=SPEC
    )
    human.act(TensorDict({}, [7]))
    assert human.slot_participant.tolist() == [0, 1, 2, 0, 1, 2, 0]
    assert torch.equal(human.delay_steps, torch.floor(human.traits.reaction_delay_s / STEP_S + 0.5).long())


def test_bad_configuration_names_the_problem():
    with pytest.raises(ValueError, match="miss_prob"):
        ParticipantRanges(miss_prob=(0.0, 1.5))
    with pytest.raises(ValueError, match="reaction_delay_s"):
        ParticipantRanges(reaction_delay_s=(0.5, 0.1))
    with pytest.raises(ValueError, match="no intervention rule"):
        ParticipantPopulation(StepExpert(), step_s=STEP_S, **NO_RULES)


def test_time_to_collision_rule_without_traffic_names_the_fix():
    with pytest.raises(KeyError, match="ttc_limit_s=null"):
        TimeToCollisionTrigger(2.0)(TensorDict({}, [3]), torch.zeros(3, 2))


def test_a_restored_participant_continues_bit_for_bit():
    def make():
        return ParticipantPopulation(
            lambda td: torch.full((td.batch_size[0], 2), 0.2),
            extra_triggers=[danger_trigger],
            **NO_RULES,
            step_s=STEP_S,
            num_participants=3,
            action_spec=SPEC,
            seed=5,
        )

    danger = torch.rand(12, 4, generator=torch.Generator().manual_seed(1)) < 0.5
    human = make()
    run(human, danger[:6])
    saved = human.state_dict()
    expected = run(human, danger[6:])
    restored = make()
    restored.load_state_dict(saved)
    got = run(restored, danger[6:])
    assert torch.equal(got[0], expected[0]) and torch.equal(got[1], expected[1])
