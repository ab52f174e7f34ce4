"""codriver-bench ppo: both sides get the same settings and networks; a tiny run through the
codriver-bench dispatcher reports consistent figures."""

import json

import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is the [bench] extra: pip install codriver[bench]")

from stable_baselines3 import PPO  # noqa: E402
from torch import nn  # noqa: E402

from codriver.bench.cli import main as bench_main  # noqa: E402
from codriver.bench.ppo import sb3_ppo_kwargs, train_config  # noqa: E402
from codriver.envs import make_env  # noqa: E402
from codriver.envs.sb3 import make_sb3_vec_env  # noqa: E402
from codriver.networks import NetworkSpec  # noqa: E402
from codriver.training.common import Trainer  # noqa: E402


def _cfg(num_envs=8, steps=8, **kwargs):
    kwargs = {
        "compile_env": False,
        "device": "cpu",
        "minibatch_size": None,
        "epochs": None,
        "overrides": ["env.track=sprint"],
        **kwargs,
    }
    return train_config(num_envs, steps, 2 * num_envs * steps, **kwargs)


def test_sb3_gets_the_algo_and_network_of_the_config():
    cfg = _cfg(overrides=["network=lane_change", "algo.gamma=0.9", "algo.loss.clip_value=0.3", "algo.epochs=5"])
    kw = sb3_ppo_kwargs(cfg)
    assert kw["policy_kwargs"]["net_arch"] == {"pi": [500, 300, 100], "vf": [500, 300, 100]}
    assert kw["policy_kwargs"]["activation_fn"] is nn.Tanh
    assert (kw["n_steps"], kw["batch_size"], kw["n_epochs"]) == (8, 16, 5)
    assert (kw["gamma"], kw["clip_range_vf"], kw["clip_range"]) == (0.9, 0.3, 0.2)
    assert kw["learning_rate"](1.0) == pytest.approx(2.5e-4) and kw["learning_rate"](0.0) == pytest.approx(0.5e-4)


def test_sb3_policy_has_as_many_parameters_as_codriver_actor_and_critic():
    cfg = _cfg()
    venv = make_sb3_vec_env("race", 8, preset=None, track="sprint")
    model = PPO("MlpPolicy", venv, device="cpu", **sb3_ppo_kwargs(cfg))
    spec = NetworkSpec(shared=[], actor=list(cfg.network.actor), critic=list(cfg.network.critic))
    actor, critic = spec.ppo_actor_critic(26, make_env("race", preset=None, track="sprint").action_spec_unbatched)

    def count(module):
        return sum(p.numel() for p in module.parameters())

    # 26 -> h -> h -> 2 (+ 2 log-std) and 26 -> h -> h -> 1, h the default width
    h = cfg.network.actor[0]
    assert list(cfg.network.actor) == list(cfg.network.critic) == [h, h]
    expected = 2 * (26 * h + h * h + 2 * h) + 3 * (h + 1) + 2
    assert count(actor) + count(critic) == count(model.policy) == expected


def test_minibatch_defaults_to_a_quarter_of_a_small_batch_and_must_divide_it():
    assert _cfg(num_envs=8, steps=8).algo.minibatch_size == 16
    assert _cfg(num_envs=256, steps=32).algo.minibatch_size == 4096
    with pytest.raises(ValueError, match="must divide"):
        _cfg(minibatch_size=24)


def test_shared_trunk_is_refused_naming_the_key():
    with pytest.raises(ValueError, match="network.shared"):
        sb3_ppo_kwargs(_cfg(overrides=["network=race_paper"]))


def test_tiny_run_reports_both_sides(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(Trainer, "evaluate_and_log", lambda self: calls.append("eval"))
    out = tmp_path / "ppo.json"
    bench_main(
        [
            "ppo",
            "--num-envs",
            "4",
            "--steps",
            "8",
            "--rounds",
            "2",
            "--slice-s",
            "0.01",
            "--threads",
            "1",
            "--json",
            str(out),
            "env.track=sprint",
        ]
    )
    report = json.loads(out.read_text())
    case = report["cases"]["4"]
    assert case["frames_per_iteration"] == 32 and case["minibatch_size"] == 8
    rates = {}
    for side in ("codriver", "sb3"):
        r = case[side]
        assert len(r["collect_s"]) == len(r["update_s"]) == len(r["gae_s"]) == 2  # one iteration per slice
        rates[side] = [32 / (c + u) for c, u in zip(r["collect_s"], r["update_s"])]
        assert r["slices"]["slice_rates"] == pytest.approx(rates[side], rel=0.05)  # slice wall time >= iteration
        assert 0 < sum(r["torch_env_s"]) <= sum(r["env_s"]) < sum(r["collect_s"])
        assert 0 < sum(r["optimizer_s"]) < sum(r["update_s"])
    assert 0 < sum(case["codriver"]["gae_s"]) < sum(case["codriver"]["update_s"])  # GAE is in codriver's update
    assert 0 < sum(case["sb3"]["gae_s"]) < sum(case["sb3"]["collect_s"])  # and in SB3's collection
    ratios = [a / b for a, b in zip(case["codriver"]["slices"]["slice_rates"], case["sb3"]["slices"]["slice_rates"])]
    assert case["ratio"] == pytest.approx(sorted(ratios)[0] / 2 + sorted(ratios)[1] / 2, abs=0.006)
    assert calls == [], "the benchmark times the loop without evaluations"
    floor = case["floor"]
    assert len(floor["update_s"]) >= 2 and 0 < case["update_floor_ms"] < case["codriver"]["ms_per_iteration"]["update"]
    sb3_ms, env_ms = case["sb3"]["ms_per_iteration"]["total"], case["codriver"]["ms_per_iteration"]["torch_env"]
    assert case["ratio_bound"] == pytest.approx(sb3_ms / (env_ms + case["update_floor_ms"]), abs=0.01)
