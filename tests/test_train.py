"""Training runs: a seconds-long smoke run of every algorithm (run.mcap, checkpoints, the losses it
logged, the run directory printed), the console entry point and its help, resume equivalence, and a
parallel joblib sweep (slow)."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf, open_dict

from codriver.checkpoint import load_checkpoint
from codriver.config import TrainSchema, conf_dir, register
from codriver.envs import make_env
from codriver.eval.evaluate import build_policy
from codriver.logger.reader import read_attachments, read_metadata, read_scalars
from codriver.networks import AutocastHiddenLayers
from codriver.train import run
from codriver.training import common

register()
LOSS_TOPIC = {
    "ppo": "loss_objective",
    "td3": "loss_qvalue",
    "hug_td3": "loss_actor",
    "iarl_td3": "loss_actor",
    "hirl_td3": "loss_qvalue",
    "bc": "loss_bc",
    "gail_ppo": "loss_discriminator",
}


def _compose(overrides: list[str]):
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=["+experiment=smoke", "torch_threads=1", *overrides], return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg


def _small(algo: str) -> list[str]:
    """Smoke sizes, smaller still: one eval episode, short demonstrations."""
    extra = ["eval.episodes=1", "eval.max_steps=100"]
    if algo in ("bc", "gail_ppo"):
        extra.append("algo.demonstrations.frames=512")
    return extra


@pytest.mark.parametrize("algo", sorted(LOSS_TOPIC))
def test_smoke_run_every_algo(algo, tmp_path, capsys):
    cfg = _compose([f"algo={algo}", *_small(algo)])
    metrics = run(cfg, tmp_path)
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == f"codriver-train: run directory {tmp_path.resolve()}"
    frames = load_checkpoint(tmp_path, "last")["frames"]
    assert f"codriver-train: done at {frames:,} frames; run directory {tmp_path.resolve()}" in printed
    assert {"return", "length", "laps", "lap_completed"} <= set(metrics)
    assert (tmp_path / "checkpoints" / "last.pt").is_file() and (tmp_path / "checkpoints" / "best.pt").is_file()
    state = load_checkpoint(tmp_path, "last")
    expected_frames = cfg.total_frames if algo != "bc" else cfg.algo.epochs * 512
    assert state["frames"] == expected_frames
    scalars = read_scalars(tmp_path / "run.mcap")
    loss = scalars[f"/train/{LOSS_TOPIC[algo]}"]
    assert len(loss.values) >= 1 and torch.isfinite(torch.as_tensor(loss.values)).all()
    evals = scalars["/eval/return"]
    assert list(evals.steps)[0] == 0 and list(evals.steps)[-1] == expected_frames
    # the held-out circuits' centre-line reference laps, and the ratio (NaN until a lap is driven)
    assert (scalars["/eval/reference_lap_time_s"].values > 10.0).all() and "/eval/lap_time_ratio" in scalars
    config = OmegaConf.create(read_attachments(tmp_path / "run.mcap")["config.yaml"].decode())
    assert config.algo.name == algo
    assert read_metadata(tmp_path / "run.mcap")["run"]["git_revision"]


@pytest.mark.parametrize("algo", ["ppo", "td3"])
def test_bfloat16_networks_train_and_their_checkpoint_loads_at_fp32(algo, tmp_path):
    cfg = _compose([f"algo={algo}", "network.precision=bfloat16", *_small(algo)])
    run(cfg, tmp_path)
    loss = read_scalars(tmp_path / "run.mcap")[f"/train/{LOSS_TOPIC[algo]}"]
    assert len(loss.values) >= 1 and torch.isfinite(torch.as_tensor(loss.values)).all()
    state = load_checkpoint(tmp_path, "last")
    with open_dict(cfg):
        cfg.network.precision = "float32"
    env = make_env(cfg.env.scenario, batch_size=1)
    obs_dim = env.observation_spec["observation"].shape[-1]
    policy = build_policy(cfg, state, obs_dim, env.action_spec_unbatched, torch.device("cpu"))
    assert not any(isinstance(m, AutocastHiddenLayers) for m in policy.modules())


def test_a_lap_time_best_metric_keeps_the_last_checkpoint_as_best_until_a_lap(tmp_path):
    cfg = _compose(["checkpoint.best_metric=-eval/lap_time_ratio", *_small("ppo")])
    run(cfg, tmp_path)
    ratios = read_scalars(tmp_path / "run.mcap")["/eval/lap_time_ratio"].values
    assert all(math.isnan(r) for r in ratios)  # no lap in a seconds-long run
    assert load_checkpoint(tmp_path, "best")["frames"] == load_checkpoint(tmp_path, "last")["frames"]


def test_best_checkpoint_is_the_best_evaluation_even_between_checkpoints(tmp_path):
    """Evaluations every 256 frames, one checkpoint at the end: best.pt holds the frames of the
    evaluation with the highest return, wherever it fell."""
    cfg = _compose(["eval.every_frames=256", "checkpoint.every_frames=1_000_000", *_small("ppo")])
    run(cfg, tmp_path)
    returns = read_scalars(tmp_path / "run.mcap")["/eval/return"]
    best = max(range(len(returns.values)), key=lambda i: (returns.values[i], -i))
    assert load_checkpoint(tmp_path, "best")["frames"] == list(returns.steps)[best]
    assert load_checkpoint(tmp_path, "last")["frames"] == cfg.total_frames


def _final_state(path: Path) -> dict:
    return load_checkpoint(path, "last")


STANDING_STARTS = ["env.random_start=false", "env.start_speed_mps=0.0"]


@pytest.mark.parametrize(
    "algo,starts",
    [("ppo", STANDING_STARTS), ("td3", STANDING_STARTS), ("hug_td3", STANDING_STARTS), ("ppo", []), ("td3", [])],
)
def test_resume_gives_the_uninterrupted_result(algo, starts, tmp_path, monkeypatch):
    """Run A goes straight to 2048 frames; a copy of its run dir taken at the 1024-frame checkpoint
    (what a kill right after it leaves) is resumed to 2048: same parameters, bit for bit."""
    cfg = _compose([f"algo={algo}", "logger=none", *_small(algo), *starts])
    run_a, killed = tmp_path / "a", tmp_path / "killed"
    save = common.Trainer.save_checkpoint

    def save_and_snapshot(self):
        save(self)
        if self.frames == 1024 and not killed.exists():
            shutil.copytree(self.run_dir, killed)

    monkeypatch.setattr(common.Trainer, "save_checkpoint", save_and_snapshot)
    run(cfg, run_a)
    monkeypatch.setattr(common.Trainer, "save_checkpoint", save)
    assert _final_state(killed)["frames"] == 1024
    (killed / ".hydra").mkdir()
    OmegaConf.save(cfg, killed / ".hydra" / "config.yaml")
    from codriver.train import resumed_config

    with open_dict(cfg):
        cfg.resume = str(killed)
    run(resumed_config(cfg, [f"resume={killed}"]), killed)
    a, b = _final_state(run_a), _final_state(killed)
    assert a["frames"] == b["frames"] == 2048
    for name, tensor in a["policy"].items():
        assert torch.equal(tensor, b["policy"][name]), name
    for (name, x), (_, y) in zip(sorted(a["modules"]["loss"].items()), sorted(b["modules"]["loss"].items())):
        assert torch.equal(x, y), name


def test_resume_refuses_other_overrides(tmp_path):
    from codriver.train import resumed_config

    (tmp_path / ".hydra").mkdir()
    cfg = _compose([])
    OmegaConf.save(cfg, tmp_path / ".hydra" / "config.yaml")
    cfg.resume = str(tmp_path)
    assert resumed_config(cfg, [f"resume={tmp_path}", "total_frames=99"]).total_frames == cfg.total_frames
    with pytest.raises(ValueError, match="algo=td3"):
        resumed_config(cfg, [f"resume={tmp_path}", "algo=td3"])
    with pytest.raises(FileNotFoundError, match="config.yaml"):
        resumed_config(OmegaConf.merge(cfg, {"resume": str(tmp_path / "nowhere")}), [])


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "codriver.train", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


def test_module_entry_point_writes_the_run_dir(tmp_path):
    out = tmp_path / "run"
    proc = _cli(
        ["+experiment=smoke", "torch_threads=1", "eval.episodes=1", "eval.max_steps=50", f"hydra.run.dir={out}"],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "run.mcap").is_file() and (out / "checkpoints" / "last.pt").is_file()
    assert (out / ".hydra" / "config.yaml").is_file()
    assert "/eval/return" in read_scalars(out / "run.mcap")


def _user_groups(conf: Path) -> dict[str, list[str]]:
    """Every config group of the conf tree with its options, without the groups train.yaml picks by
    interpolation (``optional scale_algo: ${scale}_${algo}``: not chosen by a user)."""
    defaults = OmegaConf.to_container(OmegaConf.load(conf / "train.yaml"), resolve=False)["defaults"]
    derived = {
        key.removeprefix("optional ").strip()
        for item in defaults
        if isinstance(item, dict)
        for key, value in item.items()
        if "${" in str(value)
    }
    groups: dict[str, list[str]] = {}
    for path in sorted(conf.rglob("*.yaml")):
        group = path.parent.relative_to(conf).as_posix()
        if group != "." and group not in derived:
            groups.setdefault(group, []).append(path.stem)
    assert derived == {"eval_env", "scale_algo"} and {"env", "algo", "experiment", "hydra/launcher"} <= set(groups)
    return groups


def test_help_lists_every_group_option_and_setting_and_no_internal_group(monkeypatch, capsys):
    from codriver.train import main

    monkeypatch.setattr(sys, "argv", ["codriver-train", "--help"])
    with pytest.raises(SystemExit) as exit_info:
        main()
    text = capsys.readouterr().out
    assert exit_info.value.code == 0 and text.startswith("codriver-train: ")
    undocumented = [
        f"{group}={option}"
        for group, options in _user_groups(Path(conf_dir())).items()
        for option in options
        if not re.search(rf"^\s+\+?{re.escape(group)}={re.escape(option)}\s+\S", text, re.MULTILINE)
    ]
    assert not undocumented
    settings = {m.group(1) for m in re.finditer(r"^\s+\+?([\w/]+)[=.]", text, re.MULTILINE)}
    assert {f.name for f in dataclasses.fields(TrainSchema)} <= settings
    for internal in ("schema", "eval_env", "scale_algo"):
        assert internal not in text, internal


def test_cli_rejects_a_misspelt_key(tmp_path):
    proc = _cli(["+experiment=smoke", "algo.epoch=3"], tmp_path)
    assert proc.returncode != 0 and "algo.epoch" in proc.stderr


@pytest.mark.slow
def test_joblib_sweep_runs_in_parallel_into_named_dirs(tmp_path):
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [
            "codriver-train",
            "-m",
            "+experiment=smoke",
            "algo=ppo,td3",
            "seed=0",
            "eval.episodes=1",
            "eval.max_steps=50",
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
            f"hydra.sweep.dir={sweep}",
        ],
        cwd=tmp_path,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    dirs = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert dirs == [
        "+experiment=smoke,algo=ppo,eval.episodes=1,eval.max_steps=50,seed=0",
        "+experiment=smoke,algo=td3,eval.episodes=1,eval.max_steps=50,seed=0",
    ]
    for name in dirs:
        assert (sweep / name / "run.mcap").is_file()


def test_hirl_penalises_every_intervention_start_in_the_replay_buffer(tmp_path):
    from codriver.keys import HUMAN_INTERVENE
    from codriver.training import trainer_class

    cfg = _compose(["algo=hirl_td3", "logger=none", *_small("hirl_td3")])
    trainer = trainer_class(cfg.algo.family)(cfg, tmp_path)
    batches = trainer.batches()
    batch = next(batches)
    reward_before = batch["next", "reward"].clone()
    trainer.update(batch)
    batches.close()
    intervene, done = batch[HUMAN_INTERVENE], batch["next", "done"]
    starts = intervene.clone()
    starts[:, 1:] &= ~(intervene[:, :-1] & ~done[:, :-1])
    assert starts.any()
    term = batch["next", "reward_terms", "intervention_penalty"]
    assert torch.equal(term, starts.float() * -10.0)
    assert torch.equal(batch["next", "reward"], reward_before + term)
    assert torch.equal(trainer.buffer[:]["next", "reward"], batch.reshape(-1)["next", "reward"])


@pytest.mark.slow
def test_multi_sync_collector_steps_differently_seeded_workers(tmp_path):
    from codriver.training import trainer_class

    cfg = _compose(
        ["collector=multi_sync", "collector.num_workers=2", "collector.num_envs=4", "logger=none", "eval.episodes=1"]
    )
    trainer = trainer_class(cfg.algo.family)(cfg, tmp_path)
    batches = trainer.batches()
    batch = next(batches)
    batches.close()
    assert batch.shape == (2, 4, 16)
    road = batch["info", "road_id"]
    start = batch["observation"][:, :, 0]
    assert not torch.equal(start[0], start[1]) or not torch.equal(road[0], road[1])
    metrics = trainer.update(batch)
    assert math.isfinite(metrics["loss_objective"])
