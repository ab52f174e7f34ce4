"""Schemas of the ``algo`` config group: an algorithm's hyper-parameters and its partial loss.

The loss schemas are generated from the loss classes' signatures (``codriver.config.signature_schema``),
and the keys the trainer passes to a loss (gamma, GAE lambda, tau, the actor delay) default to that
loss's own defaults, so every default is stated once, in the class. They live here, not in
``codriver.config``, so that ``codriver-eval`` (which registers only the evaluation schemas) loads
no loss; ``codriver.config.register()`` imports this module for training.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from omegaconf import MISSING

from codriver.config import parameter_default, signature_schema
from codriver.losses.bc import BCLoss
from codriver.losses.gail import GAILDiscriminator, GAILDiscriminatorLoss, GAILReward
from codriver.losses.hug_td3 import HugTD3Loss
from codriver.losses.ppo import PPOLoss
from codriver.losses.td3 import TD3Loss

PPOLossSchema = signature_schema(PPOLoss, module=__name__, partial=True, exclude=("gamma", "lmbda"))
"""``codriver.losses.ppo.PPOLoss`` (TorchRL ``ClipPPOLoss`` + GAE) besides gamma and lambda (from the
algo node); its defaults are the race paper's Tables A.3 / A.5."""
TD3LossSchema = signature_schema(
    TD3Loss, module=__name__, partial=True, exclude=("action_spec", "bounds", "gamma", "tau", "policy_update_delay")
)
"""``codriver.losses.td3.TD3Loss`` besides the networks and the action box (given at run time) and
gamma, tau and the actor delay (from the algo node)."""
HugTD3LossSchema = signature_schema(
    HugTD3Loss, module=__name__, partial=True, exclude=("action_spec", "bounds"), bases=(TD3LossSchema,)
)
"""``codriver.losses.HugTD3Loss``: Hug-DRL eqs. (8)-(9) ``weighting: hug``, IA-RL ``fixed``,
plain TD3 ``none``; ``form: paper | code``; and every ``TD3Loss`` key."""
BCLossSchema = signature_schema(BCLoss, module=__name__, partial=True, exclude=("loss_function",))
"""``codriver.losses.bc.BCLoss``: NLL of the expert action under the TanhNormal actor."""
GAILDiscriminatorSchema = signature_schema(
    GAILDiscriminator, module=__name__, partial=True, exclude=("activation_class",)
)
"""``codriver.losses.gail.GAILDiscriminator`` (take-over thesis: 2 x 128 hidden, use_actions)."""
GAILDiscriminatorLossSchema = signature_schema(GAILDiscriminatorLoss, module=__name__, partial=True)
GAILRewardSchema = signature_schema(
    GAILReward, module=__name__, partial=True, exclude=("observation_key", "action_key")
)
"""``codriver.losses.gail.GAILReward``: extrinsic 1.0 + GAIL 0.01 (take-over thesis §4.6.4)."""


@dataclass
class DemonstrationSchema:
    """Where demonstrations come from: a saved set (``path``), a directory of participants' sets of
    which all but ``held_out``'s are used (a leave-one-out fold), or ``frames`` recorded on the fly by
    the env's expert (``source``) into ``<run dir>/demonstrations``."""

    path: Optional[str] = None
    held_out: Optional[str] = None
    frames: int = 65_536
    source: str = "expert"
    noise_std: float = 0.0
    """DART: std of the Gaussian noise on the recording expert's executed action (labels stay clean)."""


@dataclass
class DaggerSchema:
    """DAgger rounds after the first fit (Ross, Gordon and Bagnell, "A Reduction of Imitation Learning
    and Structured Prediction to No-Regret Online Learning", 2011, Algorithm 3.1 with beta_i = 0 from
    the first round on): the fitted actor drives ``frames`` training frames (deterministic), the
    scenario's expert labels every state it visits, the labelled states join the demonstration set and
    the actor is fitted again for ``epochs`` passes over all of it. ``rounds`` 0: off."""

    rounds: int = 0
    frames: int = 65_536
    epochs: int = 5


@dataclass
class ActorPretrainSchema:
    """Supervised pre-initialisation of the actor (PPO's or the TD3 family's) before reinforcement
    learning (Hug-DRL, Experiment A): ``epochs`` passes of BC over the demonstrations, the squared error
    for a deterministic actor and the negative log-likelihood for a TanhNormal one
    (``codriver.training.pretrain.pretrain_actor``); off unless ``enabled``."""

    enabled: bool = False
    epochs: int = 20
    batch_size: int = 256
    lr: float = 1e-3
    loss_function: Optional[str] = None
    """None: the likelihood or squared error above; "l2" fits a TanhNormal actor's deterministic action
    tanh(loc) by squared error instead (its scale keeps its initial value); also "l1", "mse", "smooth_l1"."""
    lr_end: Optional[float] = None
    """The learning rate falls from ``lr`` to this on a cosine over each fit (the first and every DAgger
    round's); None: constant."""
    max_grad_norm: Optional[float] = 1.0
    demonstrations: DemonstrationSchema = field(default_factory=DemonstrationSchema)
    dagger: DaggerSchema = field(default_factory=DaggerSchema)


@dataclass
class UpdateCompileSchema:
    """``compile_update``: ``torch.compile`` the losses' forward passes (PPO's minibatch loss; the TD3
    family's critic and actor losses, whose critics then run under ``torch.vmap``), so their backward
    runs AOTAutograd's compiled graph too (``codriver.compiling``). The first update compiles (tens of
    seconds on a CPU); docs/results.md has the measured gain, which decides the default."""

    compile_update: bool = False


@dataclass
class PPOAlgoSchema(UpdateCompileSchema):
    """On-policy PPO: collect B x T, GAE, ``epochs`` passes of minibatches, linear lr decay.

    Race paper Table A.3: lr decays linearly from 2.5e-4 to 0.5e-4 over training
    (``[1: 2.5, 0: 0.5] * 1e-4`` in Stable-Baselines3's progress notation), gamma 0.995, clip 0.2,
    entropy 0.01, value coefficient 0.5; Table A.5: lambda 0.95, advantage normalisation,
    max grad norm 0.5.
    """

    name: str = MISSING
    family: str = "on_policy"
    gamma: float = parameter_default(PPOLoss, "gamma")
    gae_lambda: float = parameter_default(PPOLoss, "lmbda")
    epochs: int = 4
    minibatch_size: int = 4096
    lr: float = 2.5e-4
    lr_end: float = 0.5e-4
    max_grad_norm: float = 0.5
    pretrain: ActorPretrainSchema = field(default_factory=ActorPretrainSchema)
    loss: PPOLossSchema = field(default_factory=PPOLossSchema)


@dataclass
class ExplorationSchema:
    """Additive Gaussian exploration noise, sigma annealed linearly over ``annealing_frames``."""

    sigma_init: float = 0.5
    sigma_end: float = 0.05
    annealing_frames: int = 1_000_000


@dataclass
class TD3AlgoSchema(UpdateCompileSchema):
    """Off-policy TD3 family: replay buffer on the env's device, delayed actor, soft targets;
    ``init_random_frames`` of uniform actions before the first update."""

    name: str = MISSING
    family: str = "off_policy"
    gamma: float = parameter_default(TD3Loss, "gamma")
    tau: float = parameter_default(TD3Loss, "tau")
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4
    batch_size: int = 1024
    buffer_size: int = 1_000_000
    init_random_frames: int = 50_000
    updates_per_batch: int = 64
    policy_delay: int = parameter_default(TD3Loss, "policy_update_delay")
    max_grad_norm: Optional[float] = None
    requires_human: bool = False
    exploration: ExplorationSchema = field(default_factory=ExplorationSchema)
    pretrain: ActorPretrainSchema = field(default_factory=ActorPretrainSchema)
    loss: TD3LossSchema = field(default_factory=TD3LossSchema)


@dataclass
class HugTD3AlgoSchema(TD3AlgoSchema):
    """TD3 with a human source (Hug-DRL, IA-RL, HI-RL): ``HugTD3Loss`` and an optional HI-RL
    reward penalty at the first step of every intervention (``intervention_penalty``)."""

    requires_human: bool = True
    intervention_penalty: Optional[float] = None
    loss: HugTD3LossSchema = field(default_factory=HugTD3LossSchema)


@dataclass
class BCAlgoSchema:
    """Behavioural cloning pre-training on a demonstration set (take-over thesis §4.6)."""

    name: str = MISSING
    family: str = "pretrain"
    epochs: int = 20
    batch_size: int = 1024
    lr: float = 1e-3
    lr_end: Optional[float] = None
    """The learning rate falls from ``lr`` to this on a cosine over each fit (the first and every DAgger
    round's); None: constant."""
    max_grad_norm: Optional[float] = 1.0
    demonstrations: DemonstrationSchema = field(default_factory=DemonstrationSchema)
    loss: BCLossSchema = field(default_factory=BCLossSchema)


@dataclass
class BehavioralCloningSchema:
    """ML-Agents' ``behavioral_cloning`` beside PPO (``codriver.training.bc_module.BCModule``): its own
    Adam at ``strength x algo.lr``, annealed linearly over ``steps`` env steps (0: constant), run after
    every PPO update; ``batch_size`` / ``num_epoch`` None take PPO's minibatch size and epochs;
    ``samples_per_update`` 0 uses every demonstration. Take-over thesis §4.6.2: strength 0.5, steps 50 000."""

    strength: float = 0.5
    steps: int = 50_000
    batch_size: Optional[int] = None
    num_epoch: Optional[int] = None
    samples_per_update: int = 0


@dataclass
class GAILPPOAlgoSchema(PPOAlgoSchema):
    """GAIL discriminator + PPO on the mixed reward (take-over thesis); ``behavioral_cloning`` (None:
    off) adds ML-Agents' BC after each PPO update."""

    family: str = "adversarial"
    discriminator_lr: float = 3e-4
    discriminator_updates_per_batch: int = 4
    discriminator_batch_size: int = 4096
    discriminator: GAILDiscriminatorSchema = field(default_factory=GAILDiscriminatorSchema)
    discriminator_loss: GAILDiscriminatorLossSchema = field(default_factory=GAILDiscriminatorLossSchema)
    reward: GAILRewardSchema = field(default_factory=GAILRewardSchema)
    demonstrations: DemonstrationSchema = field(default_factory=DemonstrationSchema)
    behavioral_cloning: Optional[BehavioralCloningSchema] = None


SCHEMAS: list[tuple[str, str, type]] = [
    ("algo", "ppo_algo", PPOAlgoSchema),
    ("algo", "td3_algo", TD3AlgoSchema),
    ("algo", "hug_td3_algo", HugTD3AlgoSchema),
    ("algo", "bc_algo", BCAlgoSchema),
    ("algo", "gail_ppo_algo", GAILPPOAlgoSchema),
]
