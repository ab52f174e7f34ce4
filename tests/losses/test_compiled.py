"""``algo.compile_update``: the compiled loss forward (``codriver.compiling.compile_loss``) gives the eager
losses and gradients, for PPO (one minibatch of ``PPOLoss``) and TD3 (``TD3Loss``'s critic and actor
losses, the critics compiled under ``torch.vmap`` against the eager loop the trainer otherwise runs).

Tolerance: rtol 1e-4, atol 1e-6 on float32; inductor fuses and reorders the reductions. Random draws
(the Monte Carlo entropy sample, TD3's target smoothing noise) come from the eager generator
(``fallback_random``), seeded alike on both sides. Compiling takes 10-40 s on a loaded 2-core CPU.
"""

from __future__ import annotations

import pytest
import torch
from torch._inductor import config as inductor_config

from codriver.compiling import compile_loss
from codriver.losses.ppo import PPOLoss
from codriver.losses.td3 import TD3Loss

from ._toys import ACTION_SPEC, make_actor, make_qvalue, make_transitions
from .test_ppo import make_critic, make_rollout, make_tanh_actor

RTOL, ATOL = 1e-4, 1e-6
PPO_TERMS = ("loss_objective", "loss_critic", "loss_entropy")


def _losses_and_grads(loss_fn, params: list[torch.nn.Parameter], batch, seed: int):
    """``loss_fn(batch)`` (a list of scalar losses) and d(sum of them)/d``params``."""
    torch.manual_seed(seed)
    losses = loss_fn(batch)
    grads = torch.autograd.grad(sum(losses), params, allow_unused=True)
    return [loss.detach() for loss in losses], [torch.zeros_like(p) if g is None else g for p, g in zip(params, grads)]


def _assert_match(eager, compiled):
    for a, b in zip(eager[0] + eager[1], compiled[0] + compiled[1]):
        torch.testing.assert_close(b, a, rtol=RTOL, atol=ATOL)


@pytest.mark.slow
def test_compiled_ppo_loss_and_gradients_match_eager():
    torch.manual_seed(0)
    loss = PPOLoss(make_tanh_actor(), make_critic())  # the Monte Carlo entropy: a random draw in the graph
    batch = make_rollout(32)
    params = list(loss.parameters())

    def terms(module):
        return lambda td: [module(td)[k] for k in PPO_TERMS]

    eager = _losses_and_grads(terms(loss), params, batch, seed=1)
    with inductor_config.patch(fallback_random=True):
        compiled = compile_loss(loss, fullgraph=False)
        result = _losses_and_grads(terms(compiled), params, batch, seed=1)
        again = _losses_and_grads(terms(compiled), params, batch, seed=2)  # a second call reuses the graph
    _assert_match(eager, result)
    assert all(torch.isfinite(t).all() for t in again[0] + again[1])
    assert float(eager[0][1]) > 0.0  # a real critic loss, not an empty graph's zeros


@pytest.mark.slow
def test_compiled_td3_losses_under_vmap_match_the_eager_loop():
    torch.manual_seed(0)
    eager_loss = TD3Loss(make_actor(), make_qvalue(), action_spec=ACTION_SPEC)  # deactivate_vmap: a loop
    compiled_loss = TD3Loss(make_actor(), make_qvalue(), action_spec=ACTION_SPEC, deactivate_vmap=False)
    compiled_loss.load_state_dict(eager_loss.state_dict())
    batch = make_transitions(32)
    with inductor_config.patch(fallback_random=True):
        pairs = {
            "critic": (eager_loss.value_loss, compile_loss(compiled_loss.value_loss, fullgraph=True)),
            "actor": (eager_loss.actor_loss, compile_loss(compiled_loss.actor_loss, fullgraph=True)),
        }
        for loss, (eager_fn, compiled_fn) in pairs.items():
            eager = _losses_and_grads(lambda td, f=eager_fn: [f(td)[0]], list(eager_loss.parameters()), batch, 3)
            result = _losses_and_grads(lambda td, f=compiled_fn: [f(td)[0]], list(compiled_loss.parameters()), batch, 3)
            _assert_match(eager, result)
            assert any(g.abs().sum() > 0 for g in result[1]), f"the {loss} loss reached no parameter"
