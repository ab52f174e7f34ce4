"""codriver.training.bc_module: ML-Agents' BC schedule (learning rate = strength x policy lr, annealed)."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from codriver.keys import ACTION, OBSERVATION
from codriver.losses.bc import BCLoss
from codriver.training.bc_module import LR_FLOOR, BCModule, bc_learning_rate

OBS_DIM, ACT_DIM, N = 3, 2, 16


def make_module(strength: float, steps: int = 100, **kwargs) -> tuple[BCModule, nn.Module]:
    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(OBS_DIM, ACT_DIM), nn.Tanh())
    demos = TensorDict({OBSERVATION: torch.randn(N, OBS_DIM), ACTION: torch.rand(N, ACT_DIM) * 2 - 1}, [N])
    loss = BCLoss(TensorDictModule(net, [OBSERVATION], [ACTION]))
    defaults = {"batch_size": N, "num_epoch": 1}
    return BCModule(loss, demos, 3e-4, strength=strength, steps=steps, **{**defaults, **kwargs}), net


def test_learning_rate_schedule_by_hand():
    # thesis: strength 0.5 of 3e-4 over 50 000 steps, linear to 1e-10
    assert bc_learning_rate(3e-4, 0.5, 50_000, 0) == pytest.approx(1.5e-4)
    assert bc_learning_rate(3e-4, 0.5, 50_000, 25_000) == pytest.approx((1.5e-4 - 1e-10) / 2 + 1e-10)
    assert bc_learning_rate(3e-4, 0.5, 50_000, 80_000) == LR_FLOOR
    assert bc_learning_rate(3e-4, 0.5, 0, 10**9) == pytest.approx(1.5e-4)


@pytest.mark.parametrize("strength", [0.5, 1.0])
def test_strength_scales_the_first_step(strength):
    """Adam's first step is lr * g / (|g| + eps): every parameter moves by strength x 3e-4."""
    module, net = make_module(strength)
    before = [p.detach().clone() for p in net.parameters()]
    out = module.update(env_steps=50)
    moved = torch.cat([(p.detach() - b).abs().flatten() for p, b in zip(net.parameters(), before)])
    assert out["bc_lr"] == pytest.approx(strength * 3e-4)
    torch.testing.assert_close(moved, torch.full_like(moved, strength * 3e-4), rtol=1e-3, atol=0.0)
    # the rate for the next update is the one of env step 50 of 100
    assert module.optimizer.param_groups[0]["lr"] == pytest.approx((strength * 3e-4 - 1e-10) / 2 + 1e-10)


def test_updates_stop_at_the_floor():
    module, net = make_module(0.5, steps=10)
    module.update(env_steps=20)  # runs at 1.5e-4, then sets the floor
    before = [p.detach().clone() for p in net.parameters()]
    out = module.update(env_steps=30)
    assert out["loss_bc"] == 0.0
    assert all(torch.equal(p, b) for p, b in zip(net.parameters(), before))


def test_epochs_and_samples_per_update_count_minibatches():
    module, _ = make_module(0.5, batch_size=4, num_epoch=3)
    calls = []
    module.loss.register_forward_hook(lambda *args: calls.append(1))
    module.update(0)
    assert len(calls) == 3 * N // 4
    module, _ = make_module(0.5, batch_size=4, num_epoch=2, samples_per_update=8)
    calls = []
    module.loss.register_forward_hook(lambda *args: calls.append(1))
    module.update(0)
    assert len(calls) == 2 * 2


def test_a_weighted_loss_is_refused():
    net = nn.Sequential(nn.Linear(OBS_DIM, ACT_DIM), nn.Tanh())
    demos = TensorDict({OBSERVATION: torch.zeros(N, OBS_DIM), ACTION: torch.zeros(N, ACT_DIM)}, [N])
    loss = BCLoss(TensorDictModule(net, [OBSERVATION], [ACTION]), strength=0.5)
    with pytest.raises(ValueError, match="strength on the learning rate|acts on the learning rate"):
        BCModule(loss, demos, 3e-4, strength=0.5, steps=10, batch_size=4, num_epoch=1)
