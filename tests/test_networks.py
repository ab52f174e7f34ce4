"""Networks from config: shapes, the shared trunk, action bounds, initialisation, bad input."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.objectives import ClipPPOLoss

from codriver.networks import NetworkSpec

LOW, HIGH = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 1.0])
SPEC = Bounded(LOW, HIGH, shape=(2,))


def _obs(n=64, f=7):
    return TensorDict({"observation": 10 * torch.randn(n, f)}, [n])


def test_ppo_actor_samples_inside_the_box_and_deterministic_is_tanh_of_loc():
    actor, critic = NetworkSpec(actor=[32], critic=[32]).ppo_actor_critic(7, SPEC)
    td = actor(_obs())
    assert td["action"].shape == (64, 2) and td["action_log_prob"].shape == (64,)
    assert ((td["action"] >= LOW) & (td["action"] <= HIGH)).all()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        det = actor(_obs())
    mid, half = (HIGH + LOW) / 2, (HIGH - LOW) / 2
    assert torch.allclose(det["action"], mid + half * torch.tanh(det["loc"]), atol=1e-5)
    assert critic(_obs())["state_value"].shape == (64, 1)


def test_race_paper_trunk_is_shared_and_sized_300_600_600():
    net = NetworkSpec(shared=[300, 600, 600], actor=[], critic=[600], activation="relu")
    actor, critic = net.ppo_actor_critic(7, SPEC)
    actor_ids, critic_ids = {id(p) for p in actor.parameters()}, {id(p) for p in critic.parameters()}
    shared = [p for p in actor.parameters() if id(p) in critic_ids]
    assert sorted(tuple(p.shape) for p in shared if p.ndim == 2) == [(300, 7), (600, 300), (600, 600)]
    value_only = [tuple(p.shape) for p in critic.parameters() if id(p) not in actor_ids and p.ndim == 2]
    assert value_only == [(600, 600), (1, 600)]
    loss = ClipPPOLoss(actor, critic)
    assert len({id(p) for p in loss.parameters()}) == len(actor_ids | critic_ids)


def test_orthogonal_init_gains_follow_stable_baselines3():
    net = NetworkSpec(actor=[64, 64], critic=[64], activation="relu", actor_out_gain=0.01)
    actor, critic = net.ppo_actor_critic(64, SPEC)
    linears = [m for m in actor.modules() if isinstance(m, nn.Linear)]
    hidden, out = linears[0].weight, linears[-1].weight
    # an orthogonal (square) matrix times its gain g has singular values g
    assert torch.allclose(torch.linalg.svdvals(hidden), torch.full((64,), math.sqrt(2.0)), atol=1e-4)
    assert torch.allclose(torch.linalg.svdvals(out), torch.full((2,), 0.01), atol=1e-6)
    assert all(torch.count_nonzero(m.bias) == 0 for m in linears)


def test_td3_actor_and_qvalue():
    net = NetworkSpec(shared=[16], actor=[16], critic=[16])
    actor, q = net.td3_actor(7, SPEC), net.qvalue(7, 2)
    td = q(actor(_obs()))
    assert ((td["action"] >= LOW) & (td["action"] <= HIGH)).all()
    assert td["state_action_value"].shape == (64, 1)
    assert [m.in_features for m in q.modules() if isinstance(m, nn.Linear)][0] == 9


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"activation": "swishy"}, "network.activation"),
        ({"actor": [64, 0]}, "network.actor"),
        ({"shared": [-3]}, "network.shared"),
        ({"precision": "float16"}, "network.precision"),
    ],
)
def test_bad_spec_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NetworkSpec(**kwargs)


def test_batched_action_spec_is_refused():
    with pytest.raises(ValueError, match="action_spec_unbatched"):
        NetworkSpec().ppo_actor_critic(7, Bounded(-1, 1, shape=(8, 2)))


def _grid_obs(n, flat=5, rows=8, cols=6, generator=None):
    return torch.randn(n, flat + rows * cols, generator=generator)


def test_grid_encoder_keeps_the_flat_columns_and_convolves_the_trailing_grid():
    from codriver.networks import GridEncoder

    encoder = GridEncoder(5 + 48, 8, 6, [4, 8], nn.ReLU)
    # 3 x 3, stride 2, padding 1: 8 x 6 -> 4 x 3 -> 2 x 2, times 8 channels
    assert encoder.out_features == 5 + 8 * 2 * 2
    obs = _grid_obs(3, generator=torch.Generator().manual_seed(0))
    out = encoder(obs)
    assert out.shape == (3, encoder.out_features)
    torch.testing.assert_close(out[:, :5], obs[:, :5])
    other_flat, other_cell = obs.clone(), obs.clone()
    other_flat[:, 0] += 1.0
    other_cell[:, 5 + 3 * 6 + 2] += 1.0  # row 3, column 2 of the grid
    torch.testing.assert_close(encoder(other_flat)[:, 5:], out[:, 5:])
    assert not torch.allclose(encoder(other_cell)[:, 5:], out[:, 5:])
    torch.testing.assert_close(encoder(other_cell)[:, :5], out[:, :5])
    torch.testing.assert_close(encoder(obs.view(1, 3, -1))[0], out)  # any leading batch shape


def test_cnn_networks_read_the_grid_for_every_family():
    net = NetworkSpec(actor=[16], critic=[16], grid=[8, 6], conv_channels=[4])
    actor, critic = net.ppo_actor_critic(53, SPEC)
    obs = TensorDict({"observation": _grid_obs(4)}, [4])
    moved = obs.clone()
    moved["observation"][:, 5:] = 1.0 - moved["observation"][:, 5:]
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert not torch.allclose(actor(obs.clone())["loc"], actor(moved.clone())["loc"])
    assert not torch.allclose(critic(obs.clone())["state_value"], critic(moved.clone())["state_value"])
    td3 = net.td3_actor(53, SPEC)
    assert td3(obs.clone())["action"].shape == (4, 2)
    q = net.qvalue(53, 2)
    with_action = obs.clone().set("action", torch.zeros(4, 2))
    moved_action = moved.clone().set("action", torch.zeros(4, 2))
    assert q(with_action)["state_action_value"].shape == (4, 1)
    assert not torch.allclose(q(with_action)["state_action_value"], q(moved_action)["state_action_value"])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(conv_channels=[8]), r"network.conv_channels needs network.grid = \[rows, cols\]"),
        (dict(conv_channels=[8], grid=[8, 0]), "network.grid"),
    ],
)
def test_cnn_spec_needs_a_grid(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NetworkSpec(**kwargs)


def test_grid_larger_than_the_observation_is_refused():
    with pytest.raises(
        ValueError, match=r"network.grid = \[8, 6\] needs 48 observation columns; the observation has 40"
    ):
        NetworkSpec(grid=[8, 6], conv_channels=[4]).ppo_actor_critic(40, SPEC)


def _families(precision: str, seed: int = 0):
    """Every network a run builds (separate and shared PPO, TD3 actor, Q-net) at ``precision``."""
    torch.manual_seed(seed)
    separate = NetworkSpec(actor=[64, 64], critic=[64, 64], precision=precision).ppo_actor_critic(7, SPEC)
    shared = NetworkSpec(shared=[64, 64], actor=[32], critic=[32], precision=precision).ppo_actor_critic(7, SPEC)
    td3 = NetworkSpec(actor=[64, 64], critic=[64, 64], precision=precision)
    return {
        "ppo_actor": separate[0],
        "ppo_critic": separate[1],
        "shared_actor": shared[0],
        "shared_critic": shared[1],
        "td3_actor": td3.td3_actor(7, SPEC),
        "qvalue": td3.qvalue(7, 2),
    }


def _outputs(module, td):
    out = module(td.clone())
    key = {"state_value", "state_action_value", "loc", "param"} & set(out.keys())
    return out[key.pop()]


def test_bfloat16_networks_load_the_fp32_state_dict_and_agree_within_bf16_resolution():
    full, half = _families("float32"), _families("bfloat16", seed=1)
    td = TensorDict({"observation": torch.randn(256, 7), "action": torch.rand(256, 2)}, [256])
    for name, module in full.items():
        assert list(half[name].state_dict()) == list(module.state_dict()), name
        half[name].load_state_dict(module.state_dict())
        expected, got = _outputs(module, td), _outputs(half[name], td)
        assert got.dtype == torch.float32, name
        error = (got - expected).abs().max() / expected.abs().max()
        # bf16 keeps 8 significant bits (relative rounding 2^-9 per product); the fp32 network's outputs
        # are not reproduced exactly, so the bf16 products did run
        assert 0 < error < 0.03, (name, error)


def _layer_output_dtypes(module, td, kind=nn.Linear) -> list[torch.dtype]:
    """The output dtype of each ``kind`` layer of ``module`` in order, over one forward and backward pass."""
    layers = [m for m in module.modules() if isinstance(m, kind)]
    dtypes = {}

    def record(layer, inputs, output):
        dtypes[layers.index(layer)] = output.dtype

    hooks = [m.register_forward_hook(record) for m in layers]
    _outputs(module, td).square().mean().backward()
    for hook in hooks:
        hook.remove()
    return [dtypes[j] for j in range(len(layers))]


def test_bfloat16_hidden_layers_run_in_bf16_the_last_linear_in_fp32_and_gradients_stay_fp32():
    full, half = _families("float32"), _families("bfloat16")
    td = TensorDict({"observation": torch.randn(512, 7), "action": torch.rand(512, 2)}, [512])
    for name in ("ppo_critic", "qvalue", "td3_actor"):
        dtypes = _layer_output_dtypes(half[name], td)
        assert dtypes == [torch.bfloat16] * (len(dtypes) - 1) + [torch.float32], name
        _outputs(full[name], td).square().mean().backward()
        for p32, p16 in zip(full[name].parameters(), half[name].parameters()):
            assert p16.grad.dtype == torch.float32
            cosine = torch.nn.functional.cosine_similarity(p32.grad.flatten(), p16.grad.flatten(), dim=0)
            assert cosine > 0.99, (name, p16.shape, cosine)


def test_bfloat16_cnn_networks_convolve_in_bf16_and_load_the_fp32_state_dict():
    def build(precision):
        torch.manual_seed(0)
        net = NetworkSpec(actor=[16], critic=[16], grid=[8, 6], conv_channels=[4, 8], precision=precision)
        return net.ppo_actor_critic(53, SPEC)[1], net.qvalue(53, 2)

    td = TensorDict({"observation": _grid_obs(64), "action": torch.rand(64, 2)}, [64])
    for full, half in zip(build("float32"), build("bfloat16")):
        half.load_state_dict(full.state_dict())
        assert _layer_output_dtypes(half, td, nn.Conv2d) == [torch.bfloat16, torch.bfloat16]
        expected, got = _outputs(full, td), _outputs(half, td)
        error = (got - expected).abs().max() / expected.abs().max()
        assert got.dtype == torch.float32 and 0 < error < 0.05, error
