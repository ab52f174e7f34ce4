"""The take-over study's participants: population mean take-over time, the outlier, replayable situations."""

import math

import pytest
import torch
from omegaconf import OmegaConf

from codriver.collectors.demonstrations import load_demonstrations
from codriver.collectors.humans.population import PopulationRanges
from codriver.collectors.humans.tor_population import (
    OUTLIER,
    THESIS_MEAN_REACTION_S,
    drive_situations,
    participant_id,
    participants_policy,
    post_tor_frames,
    record_study_participants,
    study_participants,
    study_situations,
    tor_records,
)
from codriver.keys import HUMAN_INTERVENE, INFO, OBSERVATION
from codriver.training.demonstrations import demonstration_set, fold_demonstrations

SHORT = {"road_length_m": [80.0, 120.0], "max_time_s": 20.0, "road_bank_size": 4, "tor_min_fraction": 0.2}


def test_participants_mean_take_over_time_and_outlier():
    ranges = PopulationRanges()
    drivers = study_participants(ranges=ranges, seed=3)
    assert drivers.batch_size[0] == 12 and participant_id(0) == "P01" and participant_id(11) == "P12"
    mean_s = drivers.reaction_median_s * math.exp(ranges.reaction_log_sigma**2 / 2)  # log-normal mean
    assert float(mean_s.mean()) == pytest.approx(THESIS_MEAN_REACTION_S, rel=1e-5)
    others = torch.arange(12) != OUTLIER
    assert drivers.preferred_speed_mps[OUTLIER] < drivers.preferred_speed_mps[others].min()
    assert drivers.noise_std[OUTLIER] > drivers.noise_std[others].max()
    assert drivers.reaction_median_s[OUTLIER] > drivers.reaction_median_s[others].median()


def test_situation_counts_follow_the_protocol():
    situations = study_situations(seed=1)
    assert len(situations.counts) == 12 and all(45 <= n <= 75 for n in situations.counts)
    slots = situations.slot_participant()
    assert slots.shape == (situations.total,)
    assert slots[situations.slots(5)].eq(5).all() and slots.bincount().tolist() == list(situations.counts)


def test_another_driver_meets_the_same_situations():
    """Road and TOR position depend on the slot and the seed only: a slower participant set replays them."""
    situations = study_situations(num=3, per_participant=(2, 2), **SHORT)
    drivers = study_participants(num=3, seed=0)
    env = situations.env()
    first = drive_situations(participants_policy(env, drivers, situations, seed=0), situations, env)
    slow = drivers.clone()
    slow.reaction_median_s *= 2.0
    second = drive_situations(participants_policy(env, slow, situations, seed=0), situations, env)
    a, b = tor_records(first), tor_records(second)
    assert torch.equal(a["road_id"], b["road_id"])
    torch.testing.assert_close(a["tor_position"], b["tor_position"])
    reacted = (a["reaction_time"] > 0) & (b["reaction_time"] > 0)
    assert reacted.any() and (b["reaction_time"][reacted] > a["reaction_time"][reacted]).all()
    frames = post_tor_frames(first)
    assert frames.get((INFO, "tor_issued")).all() and frames.get(HUMAN_INTERVENE).any()


def test_a_fold_never_holds_the_held_out_drivers_demonstrations(tmp_path):
    situations = study_situations(num=3, per_participant=(2, 2), **SHORT)
    records = record_study_participants(tmp_path, study_participants(num=3), situations)
    assert sorted(records) == ["P01", "P02", "P03"]
    everyone = {pid: load_demonstrations(tmp_path / pid) for pid in records}
    assert all(meta["driver"] == pid and meta["slots"] for pid, (_, meta) in everyone.items())
    fold = fold_demonstrations(tmp_path, "P02")
    assert sorted(fold) == ["P01", "P03"]
    cfg = OmegaConf.create({"path": str(tmp_path), "held_out": "P02", "frames": 0, "source": "autopilot"})
    merged = demonstration_set(cfg, None, tmp_path, "tor")
    held_out_obs = everyone["P02"][0].get(OBSERVATION)
    assert merged.numel() == sum(everyone[p][0].numel() for p in ("P01", "P03"))
    # no row of the held-out driver's observations appears in the fold's set
    assert not (merged.get(OBSERVATION)[:, None, :] == held_out_obs[None]).all(-1).any()
    with pytest.raises(ValueError, match="held_out=P2: no such driver"):
        fold_demonstrations(tmp_path, "P2")


def test_a_subset_of_slots_replays_its_situations_exactly():
    """drive_situations(slots=...) gives row b the situation of slot slots[b]: the records equal the
    full run's at those slots (a replay of one fold's participant needs only their slots)."""
    from codriver.collectors.humans.experts import ExpertPolicy, scenario_expert

    situations = study_situations(num=3, per_participant=(2, 2), **SHORT)
    full_env = situations.env()
    full = tor_records(drive_situations(ExpertPolicy(scenario_expert(full_env)), situations, full_env))
    slots = torch.tensor([5, 2, 3])
    env = situations.env(batch_size=3)
    part = tor_records(drive_situations(ExpertPolicy(scenario_expert(env)), situations, env, slots=slots))
    assert torch.equal(part["road_id"], full["road_id"][slots]) and torch.equal(part["outcome"], full["outcome"][slots])
    torch.testing.assert_close(part["tor_position"], full["tor_position"][slots])
    torch.testing.assert_close(part["average_speed"], full["average_speed"][slots])
    assert len(set(full["tor_position"][slots].tolist())) == 3  # three different situations
    with pytest.raises(ValueError, match="slots must be"):
        drive_situations(ExpertPolicy(scenario_expert(env)), situations, env, slots=torch.tensor([0, 1, 6]))
