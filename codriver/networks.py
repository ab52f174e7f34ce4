"""Policy and value networks built from config (``codriver/conf/network/*.yaml``).

``NetworkSpec`` holds layer sizes and the activation; its methods build TorchRL modules:

- ``ppo_actor_critic``: a ``ProbabilisticActor`` with a ``TanhNormal`` head (loc from the MLP, a
  state-independent learnable log-std) and a ``ValueOperator`` critic. With ``shared`` layers both
  heads sit on one trunk (race paper: 300-600-600 shared, one more 600 layer for the value).
- ``td3_actor`` / ``qvalue``: a deterministic actor squashed by ``TanhModule`` into the action box,
  and a Q(s, a) ``ValueOperator``. A ``shared`` trunk has no meaning between an actor and a Q-net
  with different inputs, so for TD3 the ``shared`` sizes become the first layers of each.

``precision="bfloat16"`` runs every MLP's hidden layers under CPU or CUDA autocast (bf16 matrix
products, fp32 weights and gradients) and its last linear layer in fp32, so values and action means keep
fp32 resolution; a ``GridEncoder``'s convolutions run under autocast too. The state dict is the fp32
network's, so a checkpoint loads at either precision.

With ``conv_channels``, every network first passes the observation's trailing ``grid`` ([rows, cols]
columns, e.g. the traffic scenarios' ``occupancy`` part) through a TorchRL ``ConvNet`` (3 x 3
kernels, stride 2) and the MLP sees the other columns followed by the flattened feature maps.

All modules take the *unbatched* action spec (``env.action_spec_unbatched``): a batched spec
makes TorchRL's losses and heads store per-env bounds.
Initialisation follows Stable-Baselines3, which the race paper used: orthogonal weights with gain
sqrt(2) in hidden layers (1 for tanh), ``actor_out_gain`` (0.01) on the action mean and 1 on values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.envs import ExplorationType
from torchrl.modules import (
    MLP,
    ActorValueOperator,
    ConvNet,
    ProbabilisticActor,
    TanhModule,
    TanhNormal,
    ValueOperator,
)

from codriver.keys import ACTION, OBSERVATION

ACTIVATIONS: dict[str, type[nn.Module]] = {
    "tanh": nn.Tanh,
    "relu": nn.ReLU,
    "elu": nn.ELU,
    "gelu": nn.GELU,
    "silu": nn.SiLU,
    "leaky_relu": nn.LeakyReLU,
}
PRECISIONS: dict[str, torch.dtype] = {"float32": torch.float32, "bfloat16": torch.bfloat16}
HIDDEN = "hidden"
"""Key of the shared trunk's output when ``shared`` layers exist."""


def _check_sizes(name: str, sizes: list[int]) -> list[int]:
    sizes = list(sizes)
    bad = [s for s in sizes if not isinstance(s, int) or s <= 0]
    if bad:
        raise ValueError(f"network.{name}: layer sizes must be positive integers, got {sizes}")
    return sizes


def _orthogonal_(module: nn.Module, hidden_gain: float, out_gain: float) -> None:
    """Orthogonal init (Stable-Baselines3 style): ``hidden_gain`` inside, ``out_gain`` on the last layer."""
    linears = [m for m in module.modules() if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        nn.init.orthogonal_(layer.weight, gain=out_gain if i == len(linears) - 1 else hidden_gain)
        nn.init.zeros_(layer.bias)


@dataclass
class NetworkSpec:
    """MLP sizes and activation for every algorithm family.

    shared: layers common to actor and critic (PPO); actor / critic: layers of each head;
    conv_channels: channels of the CNN over the observation's trailing ``grid`` (empty: none).
    """

    shared: list[int] = field(default_factory=list)
    actor: list[int] = field(default_factory=lambda: [256, 256])
    critic: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "tanh"
    orthogonal_init: bool = True
    actor_out_gain: float = 0.01
    log_std_init: float = 0.0
    grid: list[int] = field(default_factory=list)
    conv_channels: list[int] = field(default_factory=list)
    precision: str = "float32"

    def __post_init__(self) -> None:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"network.activation: unknown {self.activation!r}; choose one of {sorted(ACTIVATIONS)}")
        self.shared = _check_sizes("shared", self.shared)
        self.actor = _check_sizes("actor", self.actor)
        self.critic = _check_sizes("critic", self.critic)
        self.conv_channels = _check_sizes("conv_channels", self.conv_channels)
        self.grid = _check_sizes("grid", self.grid)
        if self.precision not in PRECISIONS:
            raise ValueError(f"network.precision: unknown {self.precision!r}; choose one of {sorted(PRECISIONS)}")
        if self.conv_channels and len(self.grid) != 2:
            raise ValueError(
                f"network.conv_channels needs network.grid = [rows, cols] (the env's occupancy_grid), got {self.grid}"
            )

    @property
    def _act(self) -> type[nn.Module]:
        return ACTIVATIONS[self.activation]

    @property
    def _hidden_gain(self) -> float:
        return 1.0 if self.activation == "tanh" else math.sqrt(2.0)

    def encoded(self, obs_dim: int, out_features: int, cells: list[int], out_gain: float, **kwargs) -> nn.Module:
        """``mlp`` on the observation, behind a ``GridEncoder`` when ``conv_channels`` are set."""
        if not self.conv_channels:
            return self.mlp(obs_dim, out_features, cells, out_gain, **kwargs)
        encoder = self.grid_encoder(obs_dim)
        return nn.Sequential(encoder, self.mlp(encoder.out_features, out_features, cells, out_gain, **kwargs))

    def grid_encoder(self, obs_dim: int) -> GridEncoder:
        """The ``GridEncoder`` of this spec's ``grid`` and ``conv_channels`` at its ``precision``."""
        return GridEncoder(obs_dim, *self.grid, self.conv_channels, self._act, PRECISIONS[self.precision])

    def mlp(
        self, in_features: int, out_features: int, cells: list[int], out_gain: float, activate_last_layer: bool = False
    ) -> nn.Module:
        """An MLP ``in_features -> cells -> out_features`` with this spec's activation and init."""
        net = MLP(
            in_features=in_features,
            out_features=out_features,
            num_cells=list(cells),
            activation_class=self._act,
            activate_last_layer=activate_last_layer,
        )
        if self.orthogonal_init:
            _orthogonal_(net, self._hidden_gain, self._hidden_gain if activate_last_layer else out_gain)
        dtype = PRECISIONS[self.precision]
        return net if dtype == torch.float32 else AutocastHiddenLayers(net, dtype)

    # ---------------------------------------------------------------- PPO (on-policy)
    def ppo_actor_critic(self, obs_dim: int, action_spec: Bounded) -> tuple[ProbabilisticActor, TensorDictModule]:
        """TanhNormal actor and state-value critic on ``OBSERVATION`` (shared trunk if ``shared``)."""
        action_spec = _unbatched_bounded(action_spec)
        act_dim = action_spec.shape[-1]
        if self.shared:
            trunk = TensorDictModule(
                self.encoded(obs_dim, self.shared[-1], self.shared[:-1], self._hidden_gain, activate_last_layer=True),
                in_keys=[OBSERVATION],
                out_keys=[HIDDEN],
            )
            head_in, in_key = self.shared[-1], HIDDEN
        else:
            trunk, head_in, in_key = None, obs_dim, OBSERVATION
        head = self.mlp if trunk is not None else self.encoded
        loc_scale = TensorDictModule(
            nn.Sequential(
                head(head_in, act_dim, self.actor, self.actor_out_gain),
                AddStateIndependentNormalScale(act_dim, init_value=self.log_std_init),
            ),
            in_keys=[in_key],
            out_keys=["loc", "scale"],
        )
        policy = ProbabilisticActor(
            loc_scale,
            in_keys=["loc", "scale"],
            out_keys=[ACTION],
            spec=action_spec,
            distribution_class=TanhNormal,
            distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
            return_log_prob=True,
            default_interaction_type=ExplorationType.RANDOM,
        )
        value = ValueOperator(head(head_in, 1, self.critic, 1.0), in_keys=[in_key])
        if trunk is None:
            return policy, value
        joint = ActorValueOperator(trunk, policy, value)
        return joint.get_policy_operator(), joint.get_value_operator()

    # ---------------------------------------------------------------- TD3 (off-policy)
    def td3_actor(self, obs_dim: int, action_spec: Bounded) -> TensorDictSequential:
        """Deterministic actor ``obs -> tanh-squashed action`` in the spec's box."""
        action_spec = _unbatched_bounded(action_spec)
        return TensorDictSequential(
            TensorDictModule(
                self.encoded(obs_dim, action_spec.shape[-1], self.shared + self.actor, self.actor_out_gain),
                in_keys=[OBSERVATION],
                out_keys=["param"],
            ),
            TanhModule(in_keys=["param"], out_keys=[ACTION], spec=action_spec),
        )

    def qvalue(self, obs_dim: int, action_dim: int) -> ValueOperator:
        """Q(s, a) on ``OBSERVATION`` and ``ACTION``, written to ``state_action_value``."""
        encoder = self.grid_encoder(obs_dim) if self.conv_channels else None
        features = obs_dim if encoder is None else encoder.out_features
        net = self.mlp(features + action_dim, 1, self.shared + self.critic, 1.0)
        return ValueOperator(_ConcatMLP(net, encoder), in_keys=[OBSERVATION, ACTION])


class AutocastHiddenLayers(nn.Sequential):
    """A ``Sequential`` MLP whose layers before its last ``nn.Linear`` run under autocast to ``dtype``
    (on the input's device type) and whose last linear layer and what follows it run in fp32. It holds
    the MLP's own children under their own names, so its state dict is the MLP's."""

    def __init__(self, mlp: nn.Sequential, dtype: torch.dtype):
        super().__init__(*mlp)
        self.dtype = dtype
        self.split = max(i for i, layer in enumerate(self) if isinstance(layer, nn.Linear))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        layers = list(self)
        with torch.autocast(x.device.type, dtype=self.dtype):
            for layer in layers[: self.split]:
                x = layer(x)
        x = x.float()
        for layer in layers[self.split :]:
            x = layer(x)
        return x


class GridEncoder(nn.Module):
    """[..., F] observations whose last rows x cols columns are a grid (row-major) -> [..., F - rows x
    cols + C]: the other columns, then the grid's feature maps from a ``ConvNet`` (3 x 3 kernels,
    stride 2, padding 1, ``channels`` per layer), flattened to C values; the convolutions run under
    autocast to ``dtype`` unless it is fp32, and the feature maps come out fp32."""

    def __init__(
        self,
        obs_dim: int,
        rows: int,
        cols: int,
        channels: list[int],
        activation: type[nn.Module],
        dtype: torch.dtype = torch.float32,
    ):
        super().__init__()
        if rows * cols > obs_dim:
            grid = f"network.grid = [{rows}, {cols}]"
            raise ValueError(f"{grid} needs {rows * cols} observation columns; the observation has {obs_dim}")
        self.rows, self.cols, self.flat, self.dtype = rows, cols, obs_dim - rows * cols, dtype
        self.conv = ConvNet(
            in_features=1, num_cells=list(channels), kernel_sizes=3, strides=2, paddings=1, activation_class=activation
        )
        with torch.no_grad():
            self.out_features = self.flat + self.conv(torch.zeros(1, 1, rows, cols)).shape[-1]

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        lead = observation.shape[:-1]
        grid = observation[..., self.flat :].reshape(-1, 1, self.rows, self.cols)
        with torch.autocast(grid.device.type, dtype=self.dtype, enabled=self.dtype != torch.float32):
            features = self.conv(grid)
        return torch.cat([observation[..., : self.flat], features.float().reshape(*lead, -1)], -1)


class _ConcatMLP(nn.Module):
    """Runs ``net(cat(encoder(observation), action))`` so a ValueOperator can feed it several keys."""

    def __init__(self, net: nn.Module, encoder: nn.Module | None = None):
        super().__init__()
        self.net, self.encoder = net, encoder

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        features = observation if self.encoder is None else self.encoder(observation)
        return self.net(torch.cat([features, action], dim=-1))


def _unbatched_bounded(spec: Bounded) -> Bounded:
    if spec.ndim != 1 or not isinstance(spec, Bounded):
        raise ValueError(
            f"expected the unbatched Bounded action spec (shape [A]), got {type(spec).__name__} "
            f"of shape {tuple(spec.shape)}; pass env.action_spec_unbatched"
        )
    return spec
