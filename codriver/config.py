"""Structured-config schemas of the training application, registered in Hydra's ConfigStore.

Every group YAML under ``codriver/conf/<group>/`` starts with
``defaults: [/schema/<group>@_here_: <schema>, _self_]`` (schemas live in the ConfigStore group
``schema/<group>``, so they are not choices of ``<group>`` themselves), so its keys and value
types are checked when Hydra composes the config: a misspelt key (``algo.epoch=3``) or a wrong
type (``algo.epochs=three``) fails at compose time and the error names the key. Groups and their
schemas:

| group | schema(s) | instantiated into |
|---|---|---|
| ``env`` | ``race_env``, ``tor_env``, ``overtake_env``, ``lane_change_env`` | ``make_env(...)`` -> ``DrivingEnv`` |
| ``algo`` | ``ppo_algo``, ``td3_algo``, ``bc_algo``, ``gail_ppo_algo`` | hyper-parameters + ``algo.loss`` |
| ``network`` | ``network`` | ``codriver.networks.NetworkSpec`` |
| ``collector`` | ``collector`` | ``codriver.collectors.factory.CollectorSpec`` |
| ``logger`` | ``mcap_logger``, ``no_logger`` | a ``torchrl`` ``Logger`` or ``None`` |
| ``human`` | ``no_human``, ``simulated_human``, ``window_human``, ``participant_population`` | a human source |

Each default is stated once: ``network`` and ``collector`` are their classes (dataclasses) with a
``_target_``, as the env schemas are the scenario configs; the loss and human schemas are generated
from their classes' signatures (``signature_schema``); the values of the run-level keys live in
``conf/train.yaml``.

``register()`` is idempotent and runs when ``codriver.train`` / ``codriver.eval.evaluate`` import
(``register(train=False)`` there: evaluation loads no loss).
"""

from __future__ import annotations

import collections.abc
import dataclasses
import inspect
import types
import typing
from dataclasses import dataclass, field, make_dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional

import torch
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from codriver.collectors.factory import CollectorSpec
from codriver.collectors.humans.participants import ParticipantPopulation, ParticipantRanges
from codriver.collectors.humans.simulated import DeviationTrigger, SimulatedHuman
from codriver.envs.config import LaneChangeConfig, OvertakeConfig, RaceConfig, TorConfig
from codriver.envs.presets import hydra_nodes
from codriver.logger.progress import TrainProgress
from codriver.networks import NetworkSpec
from codriver.window.humans import TrainingHuman

_PLAIN_TYPES = (bool, int, float, str)


def _config_type(hint: Any, where: str) -> Any:
    """The OmegaConf type of a parameter annotated ``hint``: ``X | None`` -> ``Optional[X]``, a
    ``Literal`` of strings -> ``str``, a list / tuple / sequence of X -> ``List[X]``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint in _PLAIN_TYPES:
        return hint
    if origin in (typing.Union, types.UnionType) and len(args) == 2 and type(None) in args:
        return Optional[_config_type(next(a for a in args if a is not type(None)), where)]
    if origin is typing.Literal and all(isinstance(a, str) for a in args):
        return str
    if (
        origin in (list, tuple, collections.abc.Sequence)
        and args
        and args[0] in _PLAIN_TYPES
        and (origin is not tuple or args[1:] == (Ellipsis,))
    ):
        return List[args[0]]
    raise TypeError(f"{where}: annotation {hint!r} has no config type; exclude the parameter (the run passes it)")


def _config_field(default: Any) -> Any:
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda: list(default))
    return field(default=default)


def signature_schema(
    target: type,
    *,
    module: str,
    exclude: Iterable[str] = (),
    required: Iterable[str] = (),
    partial: bool = False,
    nested: Iterable[tuple[str, type]] = (),
    bases: tuple[type, ...] = (),
) -> type:
    """The structured-config schema ``<Target>Schema`` of ``target``: ``_target_`` names it and every
    keyword parameter with a default is a typed key with that default, so each default is stated
    once, in ``target``'s signature.

    Parameters without a default are what the run passes (networks, the expert) unless named in
    ``required`` (a key the config must set); ``exclude`` drops parameters the run passes although
    they have defaults, or that no config can hold (modules, tensordict keys); ``nested``:
    ``(parameter, schema)`` of arguments that are themselves instantiated; ``partial``: instantiate
    into a partial that the run calls with the rest. The schema must be bound to its own name in
    ``module``, so that configs holding it pickle (``multi_sync`` workers).
    """
    where = f"{target.__module__}.{target.__qualname__}"
    hints = typing.get_type_hints(target.__init__)
    params = {name: p for name, p in inspect.signature(target.__init__).parameters.items() if name != "self"}
    exclude, required, nested = set(exclude), set(required), dict(nested)
    unknown = sorted((exclude | required | set(nested)) - set(params))
    if unknown:
        raise TypeError(f"{where} has no parameter(s) {unknown}")
    fields: list[tuple[str, Any, Any]] = [("_target_", str, field(default=where))]
    if partial:
        fields.append(("_partial_", bool, field(default=True)))
    for name, p in params.items():
        if name in nested:
            fields.append((name, nested[name], field(default_factory=nested[name])))
            continue
        if name in exclude or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        if p.default is p.empty and name not in required:
            continue
        if name not in hints:
            raise TypeError(f"{where}: parameter {name!r} has no annotation; exclude it or annotate it")
        default = MISSING if p.default is p.empty else p.default
        fields.append((name, _config_type(hints[name], f"{where}({name})"), _config_field(default)))
    schema = make_dataclass(f"{target.__name__}Schema", fields, bases=bases)
    schema.__module__ = module
    schema.__doc__ = f"``{where}``: its keyword parameters with their defaults."
    return schema


def parameter_default(target: Any, name: str) -> Any:
    """The default of ``target``'s parameter ``name`` (for a key the run passes to it)."""
    default = inspect.signature(target.__init__).parameters[name].default
    if default is inspect.Parameter.empty:
        raise TypeError(f"{target.__qualname__}({name}) has no default")
    return default


# ---------------------------------------------------------------------------------------------
# env


@dataclass
class _MakeEnvArgs:
    """Arguments of ``codriver.envs.make_env(scenario, batch_size, device, seed, **overrides)``
    besides the scenario's own fields. ``batch_size`` follows the collector and ``device`` the run,
    so one switch moves everything."""

    _target_: str = "codriver.envs.make_env"
    _convert_: str = "all"
    scenario: str = MISSING
    batch_size: int = "${collector.num_envs}"  # type: ignore[assignment]
    device: str = "${resolve_device:${device}}"
    seed: int = "${seed}"  # type: ignore[assignment]


@dataclass
class RaceEnvSchema(RaceConfig, _MakeEnvArgs):
    """``env=race``: every ``RaceConfig`` field is a typed key (``env.lidar_rays=9``)."""

    scenario: str = "race"


@dataclass
class TorEnvSchema(TorConfig, _MakeEnvArgs):
    """``env=tor``: every ``TorConfig`` field is a typed key."""

    scenario: str = "tor"


@dataclass
class OvertakeEnvSchema(OvertakeConfig, _MakeEnvArgs):
    """``env=overtake``: every ``OvertakeConfig`` field is a typed key (``env.layout=test2``)."""

    scenario: str = "overtake"


@dataclass
class LaneChangeEnvSchema(LaneChangeConfig, _MakeEnvArgs):
    """``env=lane_change``: every ``LaneChangeConfig`` field is a typed key (``env.traffic.max_vehicles=12``)."""

    scenario: str = "lane_change"


# ---------------------------------------------------------------------------------------------
# networks


@dataclass
class NetworkSchema(NetworkSpec):
    """``network``: every ``NetworkSpec`` field is a typed key (``network.actor=[64,64]``)."""

    _target_: str = "codriver.networks.NetworkSpec"
    _convert_: str = "all"


# ---------------------------------------------------------------------------------------------
# collector


@dataclass
class CollectorSchema(CollectorSpec):
    """``collector``: every ``CollectorSpec`` field is a typed key (``collector.num_envs=64``)."""

    _target_: str = "codriver.collectors.factory.CollectorSpec"


# ---------------------------------------------------------------------------------------------
# logger, human, evaluation, checkpoints


@dataclass
class LoggerSchema:
    """``codriver.logger.MCAPLogger`` arguments: ``<log_dir>/<exp_name>.mcap``."""

    _target_: str = "codriver.logger.mcap_logger.MCAPLogger"
    exp_name: str = "run"
    log_dir: str = "${hydra:runtime.output_dir}"
    flush_every_s: float = 5.0
    compression: str = "zstd"


@dataclass
class NoLoggerSchema:
    """``logger=none``: no file; the console progress stays."""

    _target_: Optional[str] = None


@dataclass
class NoHumanSchema:
    """``human=none``: nobody guides the agent."""

    _target_: Optional[str] = None


DeviationTriggerSchema = signature_schema(
    DeviationTrigger, module=__name__, required=("threshold",), exclude=("agent_action_key",)
)
"""When the simulated human wants control: the agent deviates from the expert by > threshold."""
SimulatedHumanSchema = signature_schema(
    SimulatedHuman,
    module=__name__,
    partial=True,
    exclude=("action_spec", "seed"),
    nested=(("trigger", DeviationTriggerSchema),),
)
"""``codriver.collectors.humans.SimulatedHuman`` around the env's autopilot (the expert, the action
spec and the seed are given at run time)."""
WindowHumanSchema = signature_schema(TrainingHuman, module=__name__, partial=True, exclude=("action_spec", "seed"))
"""``codriver.window.humans.TrainingHuman``: a person in a live window (``human=keyboard``, ``human=wheel``)."""


ParticipantRangesSchema = make_dataclass(
    "ParticipantRangesSchema",
    [
        ("_target_", str, field(default=f"{ParticipantRanges.__module__}.ParticipantRanges")),
        ("_convert_", str, field(default="all")),
    ]
    + [(f.name, List[float], _config_field(f.default)) for f in dataclasses.fields(ParticipantRanges)],
)
"""``ParticipantRanges``: a [low, high] list per trait."""
ParticipantRangesSchema.__module__ = __name__
ParticipantPopulationSchema = signature_schema(
    ParticipantPopulation,
    module=__name__,
    partial=True,
    required=("step_s",),
    exclude=("action_spec", "seed", "extra_triggers"),
    nested=(("ranges", ParticipantRangesSchema),),
)
"""``codriver.collectors.humans.ParticipantPopulation`` around the env's expert (the expert, the
action spec and the session seed are given at run time)."""


@dataclass
class ProgressSchema:
    """Console progress (``codriver.logger.progress.TrainProgress``): a bar on a TTY, else a log line."""

    enabled: Optional[bool] = parameter_default(TrainProgress, "enabled")
    log_every_s: float = parameter_default(TrainProgress, "log_every_s")


@dataclass
class EvalSchema:
    """Deterministic evaluation on the held-out road set every ``every_frames`` frames (values in
    ``conf/train.yaml``; ``env_overrides`` per scenario in ``conf/eval_env/``)."""

    every_frames: int = MISSING
    episodes: int = MISSING
    max_steps: int = MISSING
    seed: int = MISSING
    scenes: int = MISSING
    env_overrides: Dict[str, Any] = field(default_factory=dict)


@dataclass
class CheckpointSchema:
    """Checkpoints ``best.pt`` / ``last.pt`` in ``<run dir>/checkpoints`` every ``every_frames``
    (values in ``conf/train.yaml``)."""

    every_frames: int = MISSING
    save_replay_buffer: bool = MISSING
    best_metric: str = MISSING


@dataclass
class ObsNormSchema:
    """Observation standardisation (a torchrl ``ObservationNorm`` on the env), fitted once and frozen;
    saved in checkpoints. ``source``: ``env``, on ``init_steps`` random-action steps of the training
    env; ``demonstrations``, refitted on the run's demonstration set (``algo=bc``, ``gail_ppo`` or
    ``algo.pretrain``) before the policy sees it, so the clone is fitted to standardised data."""

    enabled: bool = True
    source: str = "env"
    init_steps: int = 64
    min_scale: float = 1e-3


@dataclass
class TrainSchema:
    """Top level of ``codriver/conf/train.yaml`` (which sets the values of the run-level keys)."""

    seed: int = MISSING
    device: str = MISSING  # auto | cpu | cuda | cuda:<i>
    total_frames: int = MISSING
    max_wall_s: Optional[float] = MISSING
    torch_threads: Optional[int] = MISSING  # None: cores / parallel sweep jobs
    resume: Optional[str] = MISSING
    env: Any = MISSING
    algo: Any = MISSING
    network: NetworkSchema = field(default_factory=NetworkSchema)
    collector: CollectorSchema = field(default_factory=CollectorSchema)
    logger: Any = MISSING
    human: Any = None
    obs_norm: ObsNormSchema = field(default_factory=ObsNormSchema)
    progress: ProgressSchema = field(default_factory=ProgressSchema)
    eval: EvalSchema = field(default_factory=EvalSchema)
    checkpoint: CheckpointSchema = field(default_factory=CheckpointSchema)


@dataclass
class EvaluateSchema:
    """Top level of ``codriver/conf/evaluate.yaml`` (``codriver-eval checkpoint=<run dir> ...``).

    ``env=<scenario>`` (the env group) names the scenario, default the run's; it must be the one the
    policy was trained on, and every other env field comes from the run's config unless the command
    line sets it (``env.compile=false``),
    ``track`` a built-in track or a track CSV (race), ``heldout`` the held-out road bank (else the
    training bank) when no track is given; ``env_overrides`` reach any other scenario field.
    ``plots`` draws ``episodes.png`` (false: none, e.g. a study's test layouts, which need only
    ``summary.json``). The first ``video_episodes`` episodes are filmed (bird's-eye, ``video_size_px`` square, every
    ``video_stride``-th step) into ``episode_<i>.gif`` and ``video.mcap``; 0 films none.
    ``analysis`` (race) analyses the first episode on each circuit against the car's reference lap
    (``codriver.eval.lap_analysis``): ``lap_analysis_<circuit>.png``, ``lap_analysis.md``,
    ``lap_analysis.json``, ``lap_analysis.mcap`` and its Foxglove layout.
    """

    checkpoint: str = MISSING
    which: str = "best"  # best | last
    env: Any = None
    track: Optional[str] = None
    heldout: bool = True
    env_overrides: Dict[str, Any] = field(default_factory=dict)
    episodes: int = 8
    max_steps: int = 6000
    seed: int = 12345
    device: str = "cpu"
    scenes: int = 4
    plots: bool = True
    video_episodes: int = 1
    video_stride: int = 2
    video_size_px: int = 256
    analysis: bool = False
    out: Optional[str] = None


def resolve_device(device: str) -> str:
    """``auto`` -> ``cuda`` when a GPU is visible, else ``cpu``; anything else is checked."""
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    torch.device(device)  # raises with the bad string in the message
    return device


_SCHEMAS: list[tuple[str | None, str, type]] = [
    (None, "train_schema", TrainSchema),
    (None, "evaluate_schema", EvaluateSchema),
    ("env", "race_env", RaceEnvSchema),
    ("env", "tor_env", TorEnvSchema),
    ("env", "overtake_env", OvertakeEnvSchema),
    ("env", "lane_change_env", LaneChangeEnvSchema),
    ("network", "network", NetworkSchema),
    ("collector", "collector", CollectorSchema),
    ("logger", "mcap_logger", LoggerSchema),
    ("logger", "no_logger", NoLoggerSchema),
    ("human", "no_human", NoHumanSchema),
    ("human", "simulated_human", SimulatedHumanSchema),
    ("human", "window_human", WindowHumanSchema),
    ("human", "participant_population", ParticipantPopulationSchema),
]


def register(*, train: bool = True) -> None:
    """Store the schemas in Hydra's ConfigStore and register the ``resolve_device`` resolver; with
    ``train`` also the ``algo`` schemas (``codriver.training.schemas``, which imports the losses)."""
    schemas = list(_SCHEMAS)
    if train:
        from codriver.training.schemas import SCHEMAS as ALGO_SCHEMAS

        schemas += ALGO_SCHEMAS
    cs = ConfigStore.instance()
    for group, name, node in schemas:
        cs.store(group=None if group is None else f"schema/{group}", name=name, node=node)
    for group, name, node in hydra_nodes():  # env presets, stated in codriver/envs/scenarios
        cs.store(group=group, name=name, node=node)
    if not OmegaConf.has_resolver("resolve_device"):
        OmegaConf.register_new_resolver("resolve_device", resolve_device)


def conf_dir() -> str:
    """Absolute path of the packaged config tree ``codriver/conf``."""
    return str(Path(__file__).resolve().parent / "conf")
