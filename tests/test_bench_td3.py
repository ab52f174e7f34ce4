"""codriver-bench td3: both sides get the same settings, networks and update-to-data ratio; a tiny
run through the codriver-bench dispatcher reports consistent figures."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is the [bench] extra: pip install codriver[bench]")

from hydra.utils import instantiate  # noqa: E402
from stable_baselines3 import TD3  # noqa: E402
from stable_baselines3.common.noise import VectorizedActionNoise  # noqa: E402
from torch import nn  # noqa: E402

from codriver.bench.cli import main as bench_main  # noqa: E402
from codriver.bench.td3 import random_iterations, sb3_td3_kwargs, train_config  # noqa: E402
from codriver.collectors.factory import LinearlyAnnealedGaussian  # noqa: E402
from codriver.envs import make_env  # noqa: E402
from codriver.envs.sb3 import make_sb3_vec_env  # noqa: E402
from codriver.training.common import Trainer  # noqa: E402

TINY = ["env.track=sprint", "algo.batch_size=16", "algo.updates_per_batch=4", "algo.buffer_size=1000"]


def _cfg(num_envs=8, steps=4, overrides=()):
    return train_config(num_envs, steps, compile_env=False, device="cpu", overrides=list(overrides))


def test_sb3_gets_the_algo_network_and_update_to_data_ratio_of_the_config():
    cfg = _cfg(
        overrides=[
            "network=lane_change",
            "algo.gamma=0.9",
            "algo.tau=0.01",
            "algo.batch_size=256",
            "algo.buffer_size=5000",
            "algo.init_random_frames=640",
            "algo.updates_per_batch=16",
            "algo.policy_delay=3",
            "algo.lr_actor=1e-3",
            "algo.lr_critic=1e-3",
            "algo.loss.policy_noise=0.3",
            "algo.loss.noise_clip=0.4",
        ]
    )
    assert cfg.algo.name == "td3"
    kw = sb3_td3_kwargs(cfg, action_dim=2)
    # one SB3 rollout = T = 4 vector steps of B = 8 slots = 32 frames, then 16 gradient steps: UTD 16/32
    assert kw["train_freq"] == (4, "step") and kw["gradient_steps"] == 16
    assert (kw["batch_size"], kw["buffer_size"], kw["learning_starts"]) == (256, 5000, 640)
    assert (kw["gamma"], kw["tau"], kw["policy_delay"], kw["learning_rate"]) == (0.9, 0.01, 3, 1e-3)
    assert (kw["target_policy_noise"], kw["target_noise_clip"]) == (0.3, 0.4)
    assert kw["policy_kwargs"] == {
        "net_arch": {"pi": [500, 300, 100], "qf": [500, 300, 100]},
        "activation_fn": nn.Tanh,
        "n_critics": 2,
    }


def test_sb3_actor_and_critics_have_as_many_parameters_as_codriver_networks():
    cfg = _cfg()
    venv = make_sb3_vec_env("race", 8, preset=None, track="sprint")
    model = TD3("MlpPolicy", venv, device="cpu", **sb3_td3_kwargs(cfg, action_dim=2))
    network = cfg.network
    spec = make_env("race", preset=None, track="sprint").action_spec_unbatched
    net = instantiate(network)
    actor, qvalue = net.td3_actor(26, spec), net.qvalue(26, 2)

    def count(module):
        return sum(p.numel() for p in module.parameters())

    h = network.actor[0]
    assert list(network.actor) == list(network.critic) == [h, h]
    # weights and biases of the actor 26 -> h -> h -> 2 and of each of the two critics 28 -> h -> h -> 1
    assert count(actor) == count(model.actor) == (26 * h + h * h + 2 * h) + (2 * h + 2)
    assert 2 * count(qvalue) == count(model.critic) == 2 * ((28 * h + h * h + h) + (2 * h + 1))


def test_sb3_exploration_sigma_anneals_per_frame_as_codriver_does():
    cfg = _cfg(num_envs=8, overrides=["algo.exploration.annealing_frames=1000"])
    explore = cfg.algo.exploration
    assert (explore.sigma_init, explore.sigma_end) == (0.5, 0.05)
    noise = VectorizedActionNoise(sb3_td3_kwargs(cfg, action_dim=2)["action_noise"], 8)
    ours = LinearlyAnnealedGaussian(
        spec=make_env("race", preset=None).action_spec_unbatched,
        sigma_init=explore.sigma_init,
        sigma_end=explore.sigma_end,
        annealing_num_steps=explore.annealing_frames,
    )
    # 8 frames per vector step: 80 frames (sigma 0.5 - 80 x 0.45 / 1000), then 1200 more (held at 0.05)
    for steps, sigma in ((10, 0.464), (150, 0.05)):
        draws = np.stack([noise() for _ in range(steps)])
        ours.step(8 * steps)
        assert draws.shape == (steps, 8, 2)
        assert float(ours.sigma) == pytest.approx(sigma, abs=1e-6)
        assert all(n._sigma == pytest.approx([sigma, sigma], abs=1e-6) for n in noise.noises)


def test_what_sb3_cannot_match_is_refused_naming_the_key():
    with pytest.raises(ValueError, match="algo.lr_actor"):
        sb3_td3_kwargs(_cfg(overrides=["algo.lr_actor=1e-4"]), 2)
    with pytest.raises(ValueError, match="algo.max_grad_norm"):
        sb3_td3_kwargs(_cfg(overrides=["algo.max_grad_norm=1.0"]), 2)
    with pytest.raises(ValueError, match="human guidance"):
        _cfg(overrides=["algo=hug_td3", "human=simulated"])
    with pytest.raises(ValueError, match="on_policy"):
        _cfg(overrides=["algo=ppo"])


def test_random_iterations_cover_the_random_frames_and_one_minibatch():
    # B x T = 32 frames per batch
    assert random_iterations(_cfg(overrides=["algo.init_random_frames=100", "algo.batch_size=16"])) == 4
    assert random_iterations(_cfg(overrides=["algo.init_random_frames=0", "algo.batch_size=40"])) == 2
    assert random_iterations(_cfg(overrides=["algo.init_random_frames=64", "algo.batch_size=16"])) == 2


def test_tiny_run_reports_both_sides_at_the_same_update_to_data_ratio(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(Trainer, "evaluate_and_log", lambda self: calls.append("eval"))
    out = tmp_path / "td3.json"
    bench_main(
        ["td3", "--num-envs", "4", "--steps", "8", "--rounds", "2", "--slice-s", "0.01", "--threads", "1"]
        + ["--json", str(out), *TINY, "algo.init_random_frames=40"]
    )
    case = json.loads(out.read_text())["cases"]["4"]
    assert case["frames_per_iteration"] == 32 and case["random_iterations"] == 2
    assert case["update_to_data"] == 4 / 32
    for side in ("codriver", "sb3"):
        r = case[side]
        assert len(r["collect_s"]) == len(r["update_s"]) == 2  # one iteration per slice
        assert r["updates"] == [4, 4], "every timed iteration trains, updates_per_batch gradient steps"
        rates = [32 / (c + u) for c, u in zip(r["collect_s"], r["update_s"])]
        assert r["slices"]["slice_rates"] == pytest.approx(rates, rel=0.05)  # slice wall time >= iteration
        assert 0 < sum(r["torch_env_s"]) <= sum(r["env_s"]) < sum(r["collect_s"])
        for part in ("replay_add_s", "replay_sample_s", "backward_s", "optimizer_s", "target_update_s"):
            assert all(s > 0 for s in r[part]), part
        ms = r["ms_per_iteration"]
        inside = ms["replay_sample"] + ms["losses_and_rest"] + ms["backward"] + ms["optimizer_step"]
        assert inside + ms["target_update"] == pytest.approx(ms["gradient_steps"], abs=0.31)  # each rounded to 0.1
        assert ms["losses_and_rest"] > 0
    codriver, sb3 = case["codriver"], case["sb3"]
    # codriver adds a batch to its replay buffer in the update, SB3 every step of the collection
    assert sum(codriver["replay_add_s"]) < sum(codriver["update_s"])
    assert sum(sb3["replay_add_s"]) < sum(sb3["collect_s"]) - sum(sb3["env_s"])
    ratios = [a / b for a, b in zip(codriver["slices"]["slice_rates"], sb3["slices"]["slice_rates"])]
    assert case["ratio"] == pytest.approx(sum(ratios) / 2, abs=0.006)
    assert calls == [], "the benchmark times the loop without evaluations"
    assert 0 < case["update_floor_ms"] < codriver["ms_per_iteration"]["gradient_steps"]
    sb3_ms, env_ms = sb3["ms_per_iteration"]["total"], codriver["ms_per_iteration"]["torch_env"]
    assert case["ratio_bound"] == pytest.approx(sb3_ms / (env_ms + case["update_floor_ms"]), abs=0.01)
