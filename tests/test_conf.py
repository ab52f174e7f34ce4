"""The Hydra config tree: every option of every group and every experiment preset composes and
instantiates (a real Trainer build: env, networks, loss, optimisers, human, demonstrations);
wrong keys and wrong types fail at compose time naming the key."""

from __future__ import annotations

import dataclasses
import importlib.util
import inspect
import pickle
import subprocess
import sys

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import ConfigCompositionException, InstantiationException
from hydra.utils import get_object, instantiate
from omegaconf import OmegaConf, open_dict
from torchrl.record.loggers import Logger

from codriver import config
from codriver.collectors.factory import CollectorSpec
from codriver.config import register
from codriver.envs.scenarios import SCENARIOS
from codriver.networks import NetworkSpec
from codriver.training import TRAINERS, schemas, trainer_class

register()
GROUPS = ("env", "algo", "network", "collector", "logger", "human", "scale")
TINY = [
    "+experiment=smoke",
    "collector.num_envs=4",
    "collector.steps_per_env=32",
    "eval.episodes=1",
    "obs_norm.init_steps=2",
    "env.road_bank_size=2",
]
"""Small enough that building a Trainer takes a fraction of a second."""


def _options(group: str) -> list[str]:
    with initialize_config_module("codriver.conf", version_base="1.3"):
        return sorted(GlobalHydra.instance().config_loader().get_group_options(group))


OPTIONS = {group: _options(group) for group in (*GROUPS, "experiment")}


def _compose(overrides: list[str], keep_hydra: bool = False):
    """The composed ``train`` config as the app receives it (``hydra`` node set aside)."""
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=overrides, return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    if not keep_hydra:
        with open_dict(cfg):
            del cfg["hydra"]
    return cfg


def _build(cfg, tmp_path):
    OmegaConf.resolve(cfg)
    assert not OmegaConf.missing_keys(cfg)
    return trainer_class(cfg.algo.family)(cfg, tmp_path)


def test_every_group_has_options():
    for group in (*GROUPS, "experiment"):
        assert OPTIONS[group], group
    assert set(OPTIONS["algo"]) == {"ppo", "td3", "hug_td3", "iarl_td3", "hirl_td3", "bc", "gail_ppo"}
    assert set(OPTIONS["env"]) == {"race", "tor", "overtake", "lane_change"}
    assert {"smoke", "race_paper"} <= set(OPTIONS["experiment"])


def test_default_is_ppo_on_race():
    cfg = _compose([])
    assert cfg.algo.name == "ppo" and cfg.env.scenario == "race" and cfg.env.track is None
    assert cfg.human._target_ is None and cfg.logger._target_.endswith("MCAPLogger")


def test_race_training_car_has_abs_and_the_paper_presets_drive_the_paper_car():
    """The default race env (docs/results.md) turns ABS on and draws narrow circuits with
    hairpins; race_paper and race_td3 keep the race paper's car, and the command line can turn it off."""
    default = _compose([]).env
    assert default.vehicle_params.abs_on == 1.0
    assert list(default.circuit_width_m) == [7.0, 15.0] and default.circuit_hairpin_probability == 0.1
    for overrides in (["+experiment=race_paper"], ["+experiment=race_td3"], ["env.vehicle_params.abs_on=0.0"]):
        assert _compose(overrides).env.vehicle_params.abs_on == 0.0, overrides
    td3 = _compose(["+experiment=race_td3"]).env
    assert list(td3.circuit_width_m) == [10.0, 15.0] and td3.circuit_hairpin_probability == 0.0


@pytest.mark.parametrize("algo", OPTIONS["algo"])
@pytest.mark.parametrize("env", OPTIONS["env"])
def test_algo_x_env_builds(algo, env, tmp_path):
    cfg = _compose([*TINY, f"algo={algo}", f"env={env}", "logger=none", *_small_demos(algo)])
    trainer = _build(cfg, tmp_path)
    assert trainer.family == cfg.algo.family and isinstance(trainer, TRAINERS[cfg.algo.family])
    td = trainer.env.reset()
    trainer.policy(td)
    assert td["action"].shape == (4, trainer.action_spec.shape[-1])
    assert (trainer.human is not None) == (cfg.human._target_ is not None)


def _small_demos(algo: str) -> list[str]:
    return ["algo.demonstrations.frames=64"] if algo in ("bc", "gail_ppo") else []


LOGGER_FILES = {"mcap": "run.mcap", "csv": "csv/scalars/train/x.csv", "tensorboard": "tensorboard"}


WINDOW_HUMANS = ("keyboard", "wheel")
"""Human options that open a pygame window (the [human] extra; tests/window skips without it)."""
OPTION_NEEDS = {"lane_change_cnn": ["env=lane_change", "env.occupancy_grid=[8,4]"]}
"""Overrides an option needs: the CNN reads the traffic scenarios' occupancy grid."""


@pytest.mark.parametrize("group", ["network", "collector", "logger", "human"])
def test_group_options_instantiate(group, tmp_path, monkeypatch):
    algo = "td3" if group == "human" else "ppo"
    for option in OPTIONS[group]:
        logger = [f"logger.log_dir={tmp_path}"] if group == "logger" and option != "none" else ["logger=none"]
        cfg = _compose([*TINY, f"algo={algo}", f"{group}={option}", *logger, *OPTION_NEEDS.get(option, [])])
        if group == "network":
            assert isinstance(instantiate(cfg.network), NetworkSpec)
            _build(cfg, tmp_path)
        elif group == "collector":
            spec = instantiate(cfg.collector)
            assert isinstance(spec, CollectorSpec)
            assert spec.frames_per_batch == spec.workers * cfg.collector.num_envs * cfg.collector.steps_per_env
        elif group == "logger" and option == "none":
            assert cfg.logger._target_ is None
        elif group == "logger":
            if option == "tensorboard" and importlib.util.find_spec("tensorboard") is None:
                continue  # the [tensorboard] extra (tests/logger/test_torchrl_loggers.py skips with the reason)
            logger = instantiate(cfg.logger)
            assert isinstance(logger, Logger)
            logger.log_scalar("train/x", 1.0, step=0)
            logger.shutdown()
            assert (tmp_path / LOGGER_FILES[option]).exists()
        elif option in WINDOW_HUMANS:
            if importlib.util.find_spec("pygame") is None:
                continue
            monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
            _build(cfg, tmp_path).human.window.close()
        else:
            _build(cfg, tmp_path)


@pytest.mark.parametrize("experiment", OPTIONS["experiment"])
def test_experiment_presets_build(experiment, tmp_path):
    cfg = _compose(
        [
            f"+experiment={experiment}",
            "collector.num_envs=4",
            "collector.steps_per_env=32",
            "eval.episodes=1",
            "obs_norm.init_steps=2",
            "logger=none",
            "env.road_bank_size=2",
        ]
    )
    if "minibatch_size" in cfg.algo:
        cfg.algo.minibatch_size = 32
    if "demonstrations" in cfg.algo:
        cfg.algo.demonstrations.frames = 64
        if cfg.algo.demonstrations.get("held_out") is not None:  # tor_study: recorded participants, none here
            cfg.algo.demonstrations.path = cfg.algo.demonstrations.held_out = None
    if cfg.algo.get("pretrain", {}).get("enabled"):
        cfg.algo.pretrain.demonstrations.frames = 64
        cfg.algo.pretrain.epochs = 1
        cfg.algo.pretrain.dagger.frames = 64
        cfg.algo.pretrain.dagger.epochs = 1
    trainer = _build(cfg, tmp_path)
    with torch.no_grad():
        action = trainer.eval_policy(trainer.env.reset()).get("action")
    assert action.shape == (4, trainer.action_spec.shape[-1])
    assert trainer.action_spec.is_in(action[0]) and torch.isfinite(action).all()


def test_smoke_scales_every_algo():
    for algo in OPTIONS["algo"]:
        cfg = _compose(["+experiment=smoke", f"algo={algo}"])
        assert cfg.total_frames <= 4096 and cfg.collector.num_envs <= 16
        if cfg.algo.family == "off_policy":
            assert cfg.algo.init_random_frames < cfg.total_frames
        if "minibatch_size" in cfg.algo:
            assert cfg.algo.minibatch_size <= cfg.collector.num_envs * cfg.collector.steps_per_env


def test_guided_algos_switch_the_human_and_the_cli_wins():
    assert _compose(["algo=hug_td3"]).human._target_.endswith("SimulatedHuman")
    assert _compose(["algo=td3"]).human._target_ is None
    assert _compose(["algo=hug_td3", "human.noise_std=0.3"]).human.noise_std == 0.3
    assert _compose(["algo=hug_td3", "human=none"]).human._target_ is None


def test_guided_algo_without_human_fails_naming_the_fix(tmp_path):
    cfg = _compose([*TINY, "algo=hug_td3", "human=none", "logger=none"])
    with pytest.raises(ValueError, match="human=simulated"):
        _build(cfg, tmp_path)


@pytest.mark.parametrize(
    "override, key",
    [
        ("algo.epoch=3", "algo.epoch"),
        ("algo.epochs=three", "algo.epochs"),
        ("algo.loss.clip_epsilon=wide", "algo.loss.clip_epsilon"),
        ("env.lidar_ray=9", "env.lidar_ray"),
        ("env.lidar_rays=many", "env.lidar_rays"),
        ("collector.num_envs=1.5", "collector.num_envs"),
        ("network.actor=[64,x]", "network.actor"),
        ("eval.episodes=some", "eval.episodes"),
    ],
)
def test_wrong_key_or_type_fails_at_compose_naming_the_key(override, key):
    with pytest.raises(ConfigCompositionException) as error:
        _compose([override])
    message = str(error.value) + str(error.value.__cause__)
    assert key in message


def test_bad_values_fail_at_instantiate_naming_the_field():
    with pytest.raises(InstantiationException, match="network.activation: unknown 'sigmoidish'"):
        instantiate(_compose(["network.activation=sigmoidish"]).network)
    with pytest.raises(InstantiationException, match="collector.kind: unknown 'async_magic'"):
        instantiate(_compose(["collector.kind=async_magic"]).collector)


def test_network_presets_match_the_papers():
    race = _compose(["network=race_paper"]).network
    assert list(race.shared) == [300, 600, 600] and list(race.critic) == [600] and race.activation == "relu"
    lane = _compose(["network=lane_change"]).network
    assert list(lane.actor) == [500, 300, 100] == list(lane.critic) and lane.activation == "tanh"
    actor, critic = instantiate(race).ppo_actor_critic(10, _bounded(2))
    shared = {id(p) for p in actor.parameters()} & {id(p) for p in critic.parameters()}
    assert len(shared) == 6  # 3 shared Linear layers: weight + bias


def _bounded(n):
    from torchrl.data import Bounded

    return Bounded(-torch.ones(n), torch.ones(n), shape=(n,))


def test_sweep_dirs_named_from_choices_and_seed():
    cfg = _compose(["algo=td3", "seed=2"], keep_hydra=True)
    assert cfg.hydra.sweep.subdir == "algo=td3,seed=2"
    assert "race_td3_seed2" in cfg.hydra.run.dir


def test_launchers_compose():
    joblib = _compose(["hydra/launcher=joblib"], keep_hydra=True).hydra.launcher
    assert "joblib" in joblib._target_
    pytest.importorskip(
        "hydra_plugins.hydra_submitit_launcher",
        reason="hydra-submitit-launcher is the [slurm] extra: pip install codriver[slurm]",
    )
    slurm = _compose(["hydra/launcher=slurm"], keep_hydra=True).hydra.launcher
    assert "submitit" in slurm._target_ and slurm.timeout_min == 240


def _class_defaults(target, node: dict) -> dict[str, object]:
    """Parameter -> default (``inspect.Parameter.empty`` if none) of what ``node`` instantiates:
    a dataclass's fields, a scenario config's fields (``make_env``), else the signature."""
    if target.__name__ == "make_env":
        target = SCENARIOS[node["scenario"]].config_class
    if dataclasses.is_dataclass(target):
        return {
            f.name: (
                f.default_factory()
                if f.default_factory is not dataclasses.MISSING
                else inspect.Parameter.empty
                if f.default is dataclasses.MISSING
                else f.default
            )
            for f in dataclasses.fields(target)
        }
    if not isinstance(target, type):
        return {name: p.default for name, p in inspect.signature(target).parameters.items()}
    defaults: dict[str, object] = {}
    for cls in target.__mro__:  # a class's own __init__, then its bases' while it forwards **kwargs
        if "__init__" not in vars(cls):
            continue
        params = inspect.signature(vars(cls)["__init__"]).parameters
        for name, p in params.items():
            if name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                defaults.setdefault(name, p.default)
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            break
    return defaults


def _instantiated_nodes(tree, path: str):
    if isinstance(tree, dict):
        if tree.get("_target_"):
            yield path, tree
        for key, value in tree.items():
            yield from _instantiated_nodes(value, f"{path}.{key}")


@pytest.mark.parametrize("name, schema", [(name, node) for _, name, node in (*config._SCHEMAS, *schemas.SCHEMAS)])
def test_schema_defaults_are_the_class_defaults(name, schema):
    """Every key of every node with a ``_target_`` is a parameter (or field) of the target, with the
    target's own default: a schema cannot drift from the class it configures. ``???`` keys must
    be parameters without a default; ``${...}`` keys are wiring (the run's device, batch size)."""
    tree = OmegaConf.to_container(OmegaConf.structured(schema), resolve=False)
    checked = 0
    for path, node in _instantiated_nodes(tree, name):
        target = get_object(node["_target_"])
        defaults = _class_defaults(target, node)
        signature = {} if target.__name__ != "make_env" else inspect.signature(target).parameters
        for key, value in node.items():
            if key in ("_target_", "_partial_", "_convert_") or (isinstance(value, dict) and "_target_" in value):
                continue
            if key in signature:
                continue  # make_env's own arguments: the run's batch size, device and seed
            assert key in defaults, f"{path}.{key} is not a parameter of {node['_target_']}"
            default = defaults[key]
            if value == "???":
                assert default is inspect.Parameter.empty, f"{path}.{key} is required but the class defaults it"
            elif not (isinstance(value, str) and value.startswith("${")):
                default = list(default) if isinstance(default, tuple) else default
                default = dataclasses.asdict(default) if dataclasses.is_dataclass(default) else default
                assert value == default, f"{path}.{key}: schema {value!r}, {node['_target_']} {default!r}"
            checked += 1
    assert checked or "_target_" not in tree or tree["_target_"] is None, name


def test_algo_keys_the_trainer_passes_to_the_loss_default_to_the_loss_defaults():
    from codriver.losses.ppo import PPOLoss
    from codriver.losses.td3 import TD3Loss

    ppo, td3 = _compose([]).algo, _compose(["algo=td3"]).algo
    loss_default = {
        name: p.default for cls in (PPOLoss, TD3Loss) for name, p in inspect.signature(cls).parameters.items()
    }
    assert (
        (ppo.gamma, ppo.gae_lambda)
        == (0.995, 0.95)
        == (
            inspect.signature(PPOLoss).parameters["gamma"].default,
            inspect.signature(PPOLoss).parameters["lmbda"].default,
        )
    )
    assert (td3.gamma, td3.tau, td3.policy_delay) == (0.99, 0.005, 2)
    assert td3.policy_delay == loss_default["policy_update_delay"] and td3.tau == loss_default["tau"]


def test_td3_family_shares_one_smoke_scale():
    def smoke_algo(algo):
        node = _compose(["scale=smoke", f"algo={algo}"]).algo
        return {key: node[key] for key in ("init_random_frames", "batch_size", "buffer_size", "updates_per_batch")}

    expected = {"init_random_frames": 512, "batch_size": 128, "buffer_size": 10_000, "updates_per_batch": 8}
    assert all(smoke_algo(algo) == expected for algo in ("td3", "hug_td3", "iarl_td3", "hirl_td3"))
    gail = _compose(["scale=smoke", "algo=gail_ppo"]).algo
    assert (gail.epochs, gail.minibatch_size, gail.discriminator_batch_size) == (2, 128, 256)


def test_evaluation_loads_no_loss():
    """``codriver-eval`` registers only its own schemas: importing it imports no loss module."""
    code = (
        "import sys, codriver.eval.evaluate; "
        "print(sorted(m for m in sys.modules if m.startswith(('codriver.losses', 'torchrl.objectives'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.parametrize("algo", OPTIONS["algo"])
def test_composed_configs_pickle(algo):
    """``multi_sync`` workers receive the config pickled: every schema class is importable by name."""
    cfg = _compose([f"algo={algo}"])
    assert pickle.loads(pickle.dumps(cfg)) == cfg
