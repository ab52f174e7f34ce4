"""The take-over study's per-fold comparison (hand-checked) and its power against a doubled reaction time."""

import json

import numpy as np
import pytest
from scipy import stats

from codriver.eval.tor_study import compare_fold, study_decisions


def records(positive, speed, reaction, method):
    return {
        "positive": np.array(positive, dtype=bool),
        "average_speed": np.array(speed, dtype=float),
        "reaction_time": np.array(reaction, dtype=float),
        "reaction_method": np.array(method),
    }


def test_compare_fold_by_hand():
    model = records([1, 1, 1, 0, 1, 0], [10, 11, 12, 13, 14, 15], [1.0, 1.2, -1.0, 0.9, 1.1, 1.0], [1, 1, 0, 1, 1, 1])
    human = records([0, 0, 0, 1, 1, 0], [9, 10, 12, 12, 13, 15], [1.5, 1.4, 1.6, 1.7, 1.3, 1.8], [1, 3, 2, 1, 3, 3])
    fold = compare_fold("P01", model, human)
    # discordant: model alone 3, human alone 1: exact p = 2 * P(X <= 1 | 4, 1/2) = 10/16
    assert (fold.discordant_model_only, fold.discordant_human_only) == (3, 1)
    assert fold.outcome_mcnemar_p == pytest.approx(10 / 16)
    # unpooled z: (4/6 - 2/6) / sqrt(2 * (4/6)(2/6) / 6)
    assert fold.outcome_z_unpooled == pytest.approx((2 / 6) / np.sqrt(2 * (4 / 6) * (2 / 6) / 6))
    speed = stats.ttest_rel([10, 11, 12, 13, 14, 15], [9, 10, 12, 12, 13, 15])
    assert fold.average_speed_p == pytest.approx(speed.pvalue) and fold.speed_difference_mps == pytest.approx(2 / 3)
    # the model never reacted in situation 3: 5 reaction pairs
    reaction = stats.ttest_rel([1.0, 1.2, 0.9, 1.1, 1.0], [1.5, 1.4, 1.7, 1.3, 1.8])
    assert fold.reaction_pairs == 5 and fold.reaction_time_p == pytest.approx(reaction.pvalue)
    assert fold.model_methods == {"none": 1, "accelerator": 5, "brake": 0, "steering": 0}
    assert fold.human_methods == {"none": 0, "accelerator": 2, "brake": 1, "steering": 3}
    with pytest.raises(ValueError, match="model has 2 situations, the other side 6"):
        compare_fold("P01", records([1, 0], [1, 2], [1, 1], [1, 1]), human)


def _fold(rng, median_s, reaction_factor):
    """A participant (log-normal take-over times, sigma 0.35) against a 'model' drawing its own times
    around ``reaction_factor`` x the participant's median, on the same 60 situations."""
    n = 60
    situation_speed = rng.uniform(10, 15, n)
    human_rt = median_s * np.exp(0.35 * rng.standard_normal(n))
    model_rt = reaction_factor * median_s * np.exp(0.35 * rng.standard_normal(n))
    human = records(rng.random(n) < 0.6, situation_speed + rng.normal(0, 0.5, n), human_rt, np.ones(n, int))
    model = records(rng.random(n) < 0.6, situation_speed + rng.normal(0, 0.5, n), model_rt, np.ones(n, int))
    return model, human


def test_the_pipeline_detects_a_doubled_reaction_time_and_passes_the_same_driver():
    rng = np.random.default_rng(0)
    medians = rng.uniform(1.0, 2.5, 12)
    same = [compare_fold(f"P{k + 1:02d}", *_fold(rng, m, 1.0)) for k, m in enumerate(medians)]
    doubled = [compare_fold(f"P{k + 1:02d}", *_fold(rng, m, 2.0)) for k, m in enumerate(medians)]
    assert study_decisions(same)["reaction_time"]["not_different_holm"] == 12
    assert study_decisions(same)["reaction_time"]["not_different"] >= 10
    detected = 12 - study_decisions(doubled)["reaction_time"]["not_different_holm"]
    assert detected == 12
    assert all(fold.reaction_difference_s > 0 and fold.reaction_ci_s[0] > 0 for fold in doubled)


def test_study_command_records_participants_and_runs_the_checks(tmp_path, capsys):
    from codriver.eval.evaluate import main

    participants, out = tmp_path / "participants", tmp_path / "results"
    argv = [
        "tor-study",
        str(participants),
        f"out={out}",
        "participants_count=3",
        "situations=[3,3]",
        "road_length_m=[80,120]",
        "threads=null",  # leave this process' torch threads alone
    ]
    assert main(argv) == 0
    assert sorted(p.name for p in participants.iterdir()) == ["P01", "P02", "P03"]
    study = json.loads((out / "study.json").read_text())
    assert set(study) == {"same_drivers_again", "reaction_x2"}
    assert [f["situations"] for f in study["reaction_x2"]["folds"]] == [3, 3, 3]
    tables = (out / "tables.md").read_text()
    assert "Table 5.4" in tables and "| P03 |" in tables
    assert "reaction_x2: not different (Holm)" in capsys.readouterr().out
    for check in study:
        assert (out / f"figure_5_8_{check}.png").is_file() and (out / f"figure_5_9_{check}.png").is_file()


def test_fold_policies_route_each_row_to_its_folds_model():
    """Row b gets fold row_fold[b]'s model on its own normalised observation, each model on its rows only."""
    import torch
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule

    from codriver.eval.tor_pipeline import FoldPolicies

    seen = []

    def scaled(k):
        def act(obs):
            seen.append((k, obs.shape[0]))
            return k * obs[:, :2]

        return TensorDictModule(act, in_keys=["observation"], out_keys=["action"])

    norms = [None, (torch.ones(3), 2 * torch.ones(3))]
    policy = FoldPolicies([scaled(1.0), scaled(10.0)], norms, torch.tensor([1, 0, 1, 1]))
    obs = torch.arange(12.0).reshape(4, 3)
    action = policy(TensorDict({"observation": obs}, [4])).get("action")
    fold_1 = 10 * (obs[:, :2] - 1) / 2
    expected = torch.stack([fold_1[0], obs[1, :2], fold_1[2], fold_1[3]])
    torch.testing.assert_close(action, expected)
    assert sorted(seen) == [(1.0, 1), (10.0, 3)]


@pytest.mark.slow
def test_a_trained_fold_replays_its_participants_situations(tmp_path):
    """One +experiment=tor_study fold (a seconds-long run) trained on P01 and P03, replayed on P02's
    situations: same roads and TOR positions as P02 drove, and the study's tables for that fold only."""
    import os
    import subprocess
    import sys

    import torch

    from codriver.collectors.humans.tor_population import (
        record_study_participants,
        study_participants,
        study_situations,
    )
    from codriver.eval.evaluate import main
    from codriver.eval.tor_pipeline import fold_models, load_participants, replay_folds

    participants, runs, out = tmp_path / "participants", tmp_path / "runs", tmp_path / "results"
    situations = study_situations(3, 0, (2, 2), road_length_m=[80.0, 120.0], max_time_s=6.0)
    record_study_participants(participants, study_participants(3, seed=0), situations, seed=0)
    fold = [
        "+experiment=tor_study",
        "scale=smoke",
        f"algo.demonstrations.path={participants}",
        "algo.demonstrations.held_out=P02",
        *("torch_threads=1", "logger=none", "eval.episodes=1", "eval.max_steps=20", "total_frames=64"),
        *("collector.num_envs=4", "collector.steps_per_env=16", "algo.minibatch_size=32"),
        *("network.actor=[16]", "network.critic=[16]", f"hydra.sweep.dir={runs}", "hydra.sweep.subdir=P02"),
    ]
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    subprocess.run([sys.executable, "-m", "codriver.train", "-m", *fold], check=True, env=env, timeout=600)

    loaded, human, live = load_participants(participants)
    assert loaded == situations and not live
    probe = situations.env(batch_size=1)
    models = fold_models(runs, int(probe.observation_spec["observation"].shape[-1]), probe.action_spec_unbatched)
    assert sorted(models) == ["P02"]
    replayed = replay_folds(models, situations, human)
    slots = torch.as_tensor(human["P02"]["slot"])
    assert slots.tolist() == [2, 3]
    assert torch.equal(replayed["road_id"][slots], torch.as_tensor(human["P02"]["road_id"]))
    torch.testing.assert_close(replayed["tor_position"][slots], torch.tensor(human["P02"]["tor_position"]).float())
    assert (replayed["tor_position"][:2] == 0).all()  # P01's slots: no fold, not replayed

    assert main(["tor-study", str(participants), f"runs={runs}", f"out={out}", "checks=false", "threads=null"]) == 0
    study = json.loads((out / "study.json").read_text())
    assert list(study) == ["models"] and [f["participant"] for f in study["models"]["folds"]] == ["P02"]
    assert (out / "figure_5_8_models.png").is_file()
