"""codriver.losses.HugTD3Loss: contract per mode, eq. (9) by hand, code form, TD3 equivalence, bandits."""

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.modules import ValueOperator
from torchrl.objectives import SoftUpdate
from torchrl.objectives import TD3Loss as TorchRLTD3Loss

from codriver.keys import (
    ACTION,
    DONE,
    EPISODE,
    HUMAN_ACTION,
    HUMAN_INTERVENE,
    NEXT,
    OBSERVATION,
    REWARD,
    TERMINATED,
)
from codriver.losses.hug_td3 import HugTD3Loss, q_advantage
from codriver.losses.td3 import TD3Loss

from ._contract import LossContract, forward_seeded
from ._toys import (
    ACTION_SPEC,
    QUADRATIC_BANDIT,
    FixedLinear,
    add_human,
    make_actor,
    make_qvalue,
    make_transitions,
    updates_to_solve_bandit,
)

OMEGA = 0.9


class _HugContractBase(LossContract):
    weighting = "hug"
    form = "paper"
    renamable_keys = ("reward", "terminated", "human_action", "human_intervene")

    def make_loss_and_batch(self):
        torch.manual_seed(2)
        loss = HugTD3Loss(
            make_actor(), make_qvalue(), action_spec=ACTION_SPEC, weighting=self.weighting, form=self.form
        )
        return loss, add_human(make_transitions())

    def written_keys(self, loss):
        return (loss.tensor_keys.priority,)


class TestHugPaperContract(_HugContractBase):
    pass


class TestHugCodeContract(_HugContractBase):
    form = "code"


class TestFixedWeightContract(_HugContractBase):
    weighting = "fixed"
    renamable_keys = ("reward", "human_action", "human_intervene")


class TestNoGuidanceContract(_HugContractBase):
    weighting = "none"
    renamable_keys = ("reward", "human_intervene")


# ---- hand-computable networks: pi(s) = 0.5 s, Q1(s, a) = s + 2 a, Q2(s, a) = a -----------------------
def make_hand_loss(**kwargs) -> tuple[HugTD3Loss, TensorDictModule]:
    actor = TensorDictModule(FixedLinear([[0.5]], [0.0]), [OBSERVATION], [ACTION])
    q1 = ValueOperator(FixedLinear([[1.0], [2.0]], [0.0]), in_keys=[OBSERVATION, ACTION])
    q2 = ValueOperator(FixedLinear([[0.0], [1.0]], [0.0]), in_keys=[OBSERVATION, ACTION])
    kwargs.setdefault("omega", OMEGA)
    return HugTD3Loss(actor, [q1, q2], bounds=(-1.0, 1.0), **kwargs), actor


def hand_batch(observation, human_action, intervene, episode) -> TensorDict:
    n = len(observation)
    return TensorDict(
        {
            OBSERVATION: torch.tensor(observation).reshape(n, 1),
            ACTION: torch.zeros(n, 1),
            HUMAN_ACTION: torch.tensor(human_action).reshape(n, 1),
            HUMAN_INTERVENE: torch.tensor(intervene).reshape(n, 1),
            EPISODE: torch.tensor(episode).reshape(n, 1),
            NEXT: {
                OBSERVATION: torch.zeros(n, 1),
                REWARD: torch.zeros(n, 1),
                DONE: torch.ones(n, 1, dtype=torch.bool),
                TERMINATED: torch.ones(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


# s, pi(s) = 0.5 s, Q1(s, a_h) - Q1(s, pi) = 2 (a_h - pi)
HAND = hand_batch(
    observation=[0.4, 0.4, 0.4, 0.4, -0.6, 0.0],
    human_action=[0.7, 0.2, -0.3, 0.7, 0.2, 0.25],
    intervene=[True, True, True, True, False, True],
    episode=[0, 0, 0, 10, 0, 3],
)
HAND_POLICY = torch.tensor([0.2, 0.2, 0.2, 0.2, -0.3, 0.0])
HAND_PHI = torch.tensor(
    [
        math.e - 1,  # dQ = 1, l = 0
        0.0,  # dQ = 0: the human is not better
        0.0,  # dQ = -1
        math.e - 1,  # dQ = 1 (its "episode" entry 10 is bookkeeping: l is the loss's own counter)
        0.0,  # no intervention
        math.exp(0.5) - 1,  # dQ = 0.5
    ]
)
"""phi of each HAND row at learning episode l = 0."""


def test_phi_equals_eq9_by_hand():
    """Hug-DRL eq. (9): phi = omega^l (max(exp(Q1(s, a_h) - Q1(s, pi(s))), 1) - 1)."""
    loss, _ = make_hand_loss()
    torch.testing.assert_close(loss.guidance_weight(HAND), HAND_PHI)


def test_phi_is_zero_where_the_human_is_not_better():
    loss, _ = make_hand_loss()
    n = 64
    observation = torch.rand(n) * 2 - 1
    worse_or_equal = 0.5 * observation - torch.rand(n) * 0.5 * (torch.arange(n) % 2)  # dQ <= 0
    batch = hand_batch(observation.tolist(), worse_or_equal.tolist(), [True] * n, [0] * n)
    assert (loss.guidance_weight(batch) == 0).all()
    assert loss(batch)["guidance_term"] == 0


@pytest.mark.parametrize("form", ["paper", "code"])
def test_weight_follows_omega_to_the_learning_episode(form):
    """omega^l with l the learner's episode counter (set_learning_episode), the same for every row."""
    loss, _ = make_hand_loss(form=form)
    batch = hand_batch([0.4] * 4, [0.7] * 4, [True] * 4, [0, 7, 30, 2])
    advantage = torch.full((4,), math.e - 1)
    for episode in (0, 5, 40, 300):
        loss.set_learning_episode(episode)
        decay = torch.full((4,), OMEGA**episode)
        expected = decay * advantage if form == "paper" else 3 * decay * (decay + (1 - decay) * advantage)
        torch.testing.assert_close(loss.guidance_weight(batch), expected)
    assert int(loss.state_dict()["learning_episode"]) == 300


def test_rows_episode_entries_do_not_change_the_loss():
    loss, _ = make_hand_loss()
    loss.set_learning_episode(12)
    other = HAND.clone()
    other[EPISODE] = torch.tensor([[500], [0], [3], [77], [1], [9999]])
    torch.testing.assert_close(loss(other)["loss_actor"], loss(HAND.clone())["loss_actor"])
    torch.testing.assert_close(loss.guidance_weight(other), loss.guidance_weight(HAND))
    torch.testing.assert_close(loss(HAND.clone().exclude(EPISODE))["loss_actor"], loss(HAND.clone())["loss_actor"])


def test_actor_loss_is_eq8_and_phi_carries_no_gradient():
    """loss = mean(-Q1(s, pi) + J phi (a_h - pi)^2); d/dtheta with phi held constant (pi = theta s)."""
    loss, actor = make_hand_loss()
    s = HAND[OBSERVATION].squeeze(-1)
    a_h = HAND[HUMAN_ACTION].squeeze(-1)
    j = HAND[HUMAN_INTERVENE].squeeze(-1).float()
    q1_policy = s + 2 * HAND_POLICY
    expected = (-q1_policy + j * HAND_PHI * (a_h - HAND_POLICY) ** 2).mean()
    out = loss(HAND.clone())
    torch.testing.assert_close(out["loss_actor"], expected)
    torch.testing.assert_close(out["guidance_weight"], HAND_PHI[j.bool()].mean())
    torch.testing.assert_close(out["intervention_fraction"], torch.tensor(5 / 6))
    out["loss_actor"].backward()
    grad_theta = (-2 * s + j * HAND_PHI * 2 * (HAND_POLICY - a_h) * s).mean()
    grad_bias = (-2 + j * HAND_PHI * 2 * (HAND_POLICY - a_h)).mean()
    torch.testing.assert_close(actor.module.weight.grad, grad_theta.reshape(1, 1))
    torch.testing.assert_close(actor.module.bias.grad, grad_bias.reshape(1))


def test_large_q_advantage_is_clamped_not_overflowed():
    assert q_advantage(torch.tensor([1e4]), torch.tensor([0.0]), max_exponent=20.0) == pytest.approx(math.expm1(20.0))
    loss, _ = make_hand_loss(max_exponent=5.0)
    with torch.no_grad():
        loss.qvalue_network_params["module", "weight"].mul_(1e4)  # dQ = 2e4 (a_h - pi)
    phi = loss.guidance_weight(HAND)
    torch.testing.assert_close(phi[0], torch.tensor(math.expm1(5.0)))
    assert torch.isfinite(loss(HAND.clone())["loss_actor"])


def test_code_form_masks_q_and_uses_the_target_critic():
    """Released TD3HUG.py: mean((1 - J)(-Q1) + J 3 w^l (w^l + (1 - w^l) A) (a_h - pi)^2), A from Q1'."""
    loss, _ = make_hand_loss(form="code")
    with torch.no_grad():  # online Q1 = s + 5 a; the target critics keep Q1' = s + 2 a
        loss.qvalue_network_params["module", "weight"][0, 1] = 5.0
    s = HAND[OBSERVATION].squeeze(-1)
    a_h = HAND[HUMAN_ACTION].squeeze(-1)
    j = HAND[HUMAN_INTERVENE].squeeze(-1)
    loss.set_learning_episode(10)
    decay = torch.full_like(s, OMEGA**10)
    advantage = torch.expm1((2 * (a_h - HAND_POLICY)).clamp(min=0))
    weight = torch.where(j, 3 * decay * (decay + (1 - decay) * advantage), torch.zeros(()))
    torch.testing.assert_close(loss.guidance_weight(HAND), weight)
    q_term = torch.where(j, torch.zeros(()), -(s + 5 * HAND_POLICY))
    expected = (q_term + weight * (a_h - HAND_POLICY) ** 2).mean()
    torch.testing.assert_close(loss(HAND.clone())["loss_actor"], expected)


@pytest.mark.parametrize("form", ["paper", "code"])
def test_fixed_weighting_is_ia_rl(form):
    loss, _ = make_hand_loss(weighting="fixed", fixed_weight=2.5, form=form)
    s = HAND[OBSERVATION].squeeze(-1)
    a_h = HAND[HUMAN_ACTION].squeeze(-1)
    j = HAND[HUMAN_INTERVENE].squeeze(-1)
    q_term = -(s + 2 * HAND_POLICY)
    if form == "code":
        q_term = torch.where(j, torch.zeros(()), q_term)
    expected = (q_term + j * 2.5 * (a_h - HAND_POLICY) ** 2).mean()
    torch.testing.assert_close(loss(HAND.clone())["loss_actor"], expected)
    loss.set_learning_episode(100)  # no episode decay in IA-RL
    torch.testing.assert_close(loss(HAND.clone())["loss_actor"], expected)
    torch.testing.assert_close(loss.guidance_weight(HAND), 2.5 * j.float())


def _twin_losses(**hug_kwargs) -> tuple[HugTD3Loss, TorchRLTD3Loss]:
    """A HugTD3Loss and a TorchRL TD3Loss over the same actor, critics and target parameters."""
    torch.manual_seed(3)
    actor = make_actor()
    critics = [make_qvalue(), make_qvalue()]
    hug = HugTD3Loss(actor, critics, action_spec=ACTION_SPEC, gamma=0.9, **hug_kwargs)
    reference = TorchRLTD3Loss(
        actor, critics, action_spec=ACTION_SPEC, loss_function="l2", deactivate_vmap=hug.deactivate_vmap
    )
    reference.make_value_estimator(gamma=0.9)
    SoftUpdate(reference, tau=0.005)
    reference.qvalue_network_params.data.copy_(hug.qvalue_network_params.data)
    reference.target_qvalue_network_params.data.copy_(hug.target_qvalue_network_params.data)
    reference.target_actor_network_params.data.copy_(hug.target_actor_network_params.data)
    return hug, reference


def _assert_same_as_td3(hug: HugTD3Loss, reference: TorchRLTD3Loss, batch: TensorDict) -> None:
    out_hug, out_ref = forward_seeded(hug, batch), forward_seeded(reference, batch)
    for key in reference.out_keys:
        torch.testing.assert_close(out_hug[key], out_ref[key], rtol=0, atol=0, msg=lambda m, k=key: f"{k}: {m}")
    for key in ("loss_actor", "loss_qvalue"):
        hug.zero_grad(), reference.zero_grad()
        forward_seeded(hug, batch)[key].backward()
        forward_seeded(reference, batch)[key].backward()
        for p_hug, p_ref in zip(hug.parameters(), reference.parameters(), strict=True):
            assert (p_hug.grad is None) == (p_ref.grad is None)
            if p_hug.grad is not None:
                torch.testing.assert_close(p_hug.grad, p_ref.grad, rtol=0, atol=0)


@pytest.mark.parametrize(
    "kwargs", [{}, {"form": "code"}, {"weighting": "fixed"}, {"weighting": "fixed", "form": "code"}]
)
def test_equals_torchrl_td3_without_interventions(kwargs):
    hug, reference = _twin_losses(**kwargs)
    batch = add_human(make_transitions())
    batch[HUMAN_INTERVENE] = torch.zeros_like(batch[HUMAN_INTERVENE])
    _assert_same_as_td3(hug, reference, batch)


def test_no_guidance_equals_torchrl_td3_with_interventions():
    hug, reference = _twin_losses(weighting="none")
    _assert_same_as_td3(hug, reference, add_human(make_transitions(), fraction=0.7))


def test_nan_human_actions_outside_interventions_stay_out():
    loss, _ = make_hand_loss()
    batch = HAND.clone()
    batch[HUMAN_ACTION][4] = float("nan")  # row 4 has J = 0
    torch.testing.assert_close(loss(batch)["loss_actor"], loss(HAND.clone())["loss_actor"])


def test_bad_inputs_are_named():
    loss, _ = make_hand_loss()
    for bad_episode in (-1, 2.5, True):
        with pytest.raises(ValueError, match="learning episode"):
            loss.set_learning_episode(bad_episode)
    bad = HAND.clone().exclude(HUMAN_ACTION)
    bad[HUMAN_ACTION] = torch.zeros(6, 2)
    with pytest.raises(ValueError, match="human"):
        loss(bad)
    with pytest.raises(ValueError, match="weighting"):
        make_hand_loss(weighting="paper")
    with pytest.raises(ValueError, match="form"):
        make_hand_loss(form="hug")
    with pytest.raises(ValueError, match="omega"):
        make_hand_loss(omega=1.5)


# ---- learning checks --------------------------------------------------------------------------------
SEEDS = (0, 1, 2)
BUDGET = 1500


@pytest.mark.slow
@pytest.mark.parametrize("form", ["paper", "code"])
def test_hug_td3_with_a_correct_human_solves_the_bandit(form):
    def make(actor, critic):
        return HugTD3Loss(actor, critic, bounds=(-1.0, 1.0), form=form)

    assert updates_to_solve_bandit(make, QUADRATIC_BANDIT, seed=0, human_fraction=0.3) <= BUDGET


@pytest.mark.slow
def test_the_q_gate_ignores_a_wrong_human():
    """A human biased by +0.6 from a*(s) in 30 % of the rows: the paper form's Q-gate (eq. 9) sets
    phi = 0 wherever Q1 says the human is worse, so pi still reaches a*; IA-RL's fixed weight 3 has
    no gate and settles near a* + 0.6 * 0.9 / 1.9 (the minimum of (pi - a*)^2 + 0.9 (pi - a* - 0.6)^2).
    Measured: the paper form solves it in 400 updates (seed 0; 180 with seed 1).
    """

    def paper(actor, critic):
        return HugTD3Loss(actor, critic, bounds=(-1.0, 1.0), form="paper", omega=1.0)

    def fixed(actor, critic):
        return HugTD3Loss(actor, critic, bounds=(-1.0, 1.0), weighting="fixed", omega=1.0)

    wrong = {"human_fraction": 0.3, "human_bias": 0.6}
    assert updates_to_solve_bandit(paper, seed=0, **wrong) <= BUDGET
    assert updates_to_solve_bandit(fixed, seed=0, max_updates=800, **wrong) > 800


@pytest.mark.slow
def test_hug_td3_code_form_solves_the_bandit_in_fewer_updates_than_td3():
    """Measured (this bandit, seeds 0-2): code form 130 / 100 / 160 updates, TD3 390 / 230 / 270.

    The paper form is not compared: its weight is gated by the critic's advantage and vanishes as
    pi(s) nears a_human, so here it needs about as many updates as TD3 (430 / 280 / 380); the code
    form's floor 3 omega^(2l) keeps the imitation term on from the first update.
    """

    def td3(actor, critic):
        return TD3Loss(actor, critic, bounds=(-1.0, 1.0))

    def hug(actor, critic):
        return HugTD3Loss(actor, critic, bounds=(-1.0, 1.0), form="code")

    for seed in SEEDS:
        n_td3 = updates_to_solve_bandit(td3, seed=seed, human_fraction=0.0)
        n_hug = updates_to_solve_bandit(hug, seed=seed, human_fraction=0.3)
        assert n_hug < n_td3, f"seed {seed}: Hug-TD3 {n_hug} updates, TD3 {n_td3}"
