"""``codriver-eval hug-study``: a synthetic study multirun in both forms of the guidance loss read back
into the Hug-DRL comparison, with hand-computed asymptotic rewards, % over TD3, F statistics,
intervention and success rates, the forms' Welch t-test and the per-participant results."""

import json
import math

import pytest
from hydra import compose, initialize_config_module

from codriver.config import register
from codriver.eval.evaluate import main as eval_main
from codriver.eval.hug_study import load_study, run_form, study_report
from codriver.logger import MCAPLogger

register()
ASYMPTOTE = {
    ("td3", None): [1.0, 2.0, 3.0],
    ("hug_td3", "paper"): [4.0, 5.0, 6.0],
    ("iarl_td3", "paper"): [7.0, 8.0, 9.0],
    ("hirl_td3", "paper"): [2.0, 3.0, 4.0],
    ("hug_td3", "code"): [7.0, 8.0, 9.0],
}
"""The last reward per step of each seed's run; the earlier batches hold 0. TD3 has no loss form,
HI-RL's (``weighting: none``) is ignored: both are shared by the two forms; no IA-RL in code form."""
WEIGHTING = {"hug_td3": "hug", "iarl_td3": "fixed", "hirl_td3": "none"}


def _participants(seed):
    """Two participants; participant 0 drives 10 (seed + 1) of its 100 steps, starting seed interventions."""
    rows = [
        {"id": 0, "reaction_delay_s": 0.2, "steering_noise_std": 0.05, "steering_bias": 0.01, "miss_prob": 0.1,
         "wrong_share": 0.0, "slots": 1, "steps": 100, "human_steps": 10 * (seed + 1), "interventions": seed,
         "reward": 50.0, "episodes": 2},
        {"id": 1, "reaction_delay_s": 0.4, "steering_noise_std": 0.0, "steering_bias": -0.02, "miss_prob": 0.0,
         "wrong_share": 0.1, "slots": 2, "steps": 200, "human_steps": 20, "interventions": 4, "reward": -100.0,
         "episodes": 1},
    ]  # fmt: skip
    return {"frames": 300, "population_seed": 0, "participants": rows}


def _job(job_dir, method, form, seed, final, success):
    (job_dir / ".hydra").mkdir(parents=True)
    (job_dir / ".hydra" / "overrides.yaml").write_text(f"- study_method={method}\n- seed={seed}\n")
    loss = "" if form is None else f"\n  loss:\n    form: {form}\n    weighting: {WEIGHTING[method]}"
    (job_dir / ".hydra" / "config.yaml").write_text(f"seed: {seed}\nalgo:\n  name: {method}{loss}\n")
    if method == "hug_td3" and form == "paper":
        (job_dir / "participants.json").write_text(json.dumps(_participants(seed)))
    logger = MCAPLogger("run", job_dir, handle_sigterm=False)
    for batch in range(5):
        step = 128 * (batch + 1)
        logger.log_scalar("train/reward_per_step", final if batch == 4 else 0.0, step=step)
        logger.log_scalar("train/episode_length", 10.0 * (batch + 1), step=step)
        if method != "td3":
            logger.log_scalar("train/intervention_starts", float(batch), step=step)  # 0+1+2+3+4 = 10 in 640 frames
            logger.log_scalar("train/intervention_rate", 0.1 * batch, step=step)
    logger.shutdown()
    (job_dir / "checkpoints").mkdir()
    (job_dir / "checkpoints" / "last.pt").write_bytes(b"")
    layout = job_dir / "eval" / "test1"
    layout.mkdir(parents=True)
    (layout / "summary.json").write_text(json.dumps({"mean": {"reached_end": success, "collision": 1 - success}}))


@pytest.fixture
def study(tmp_path):
    root = tmp_path / "multirun"
    for (method, form), finals in ASYMPTOTE.items():
        for seed, final in enumerate(finals):
            _job(root / f"{method}_{form}_{seed}", method, form, seed, final, success=0.5 if seed == 0 else 1.0)
    return root


def test_the_report_holds_the_hand_computed_comparison(study):
    runs, skipped = load_study(study)
    assert not skipped and len(runs) == 15
    report = study_report(runs, asymptote_fraction=0.2)  # the last of 5 batches
    assert list(report["forms"]) == ["paper", "code"]
    methods = report["forms"]["paper"]["methods"]
    assert list(methods) == ["hug_td3", "iarl_td3", "hirl_td3", "td3"]  # the paper's order
    assert methods["td3"]["asymptotic_reward"] == pytest.approx([2.0, 1.0])
    assert methods["hug_td3"]["over_td3_pct"] == pytest.approx(100 * (5 - 2) / 2)
    assert methods["iarl_td3"]["over_td3_pct"] == pytest.approx(100 * (8 - 2) / 2)
    assert methods["td3"]["over_td3_pct"] is None and methods["hug_td3"]["paper_over_td3_pct"] == 31.9
    assert methods["hug_td3"]["reward_per_step"][0] == pytest.approx(5.0 / 5)  # the mean of 0, 0, 0, 0, 5 ... per seed
    assert methods["hug_td3"]["episode_length"][0] == pytest.approx(30.0)
    assert methods["hug_td3"]["interventions_per_1k_steps"][0] == pytest.approx(1000 * 10 / 640)
    assert methods["hug_td3"]["human_share"][0] == pytest.approx(0.2)  # (0 + 0.1 + 0.2 + 0.3 + 0.4) / 5
    assert methods["hug_td3"]["human_share_late"][0] == pytest.approx(0.4)  # the last batch
    assert math.isnan(methods["td3"]["interventions_per_1k_steps"][0])
    assert methods["td3"]["layouts"]["test1"]["success"][0] == pytest.approx((0.5 + 1 + 1) / 3)
    assert methods["td3"]["shared"] and methods["hirl_td3"]["shared"] and not methods["hug_td3"]["shared"]
    # means 5, 8, 3, 2 (grand 4.5): SS_between = 3 (0.25 + 12.25 + 2.25 + 6.25) = 63 (df 3), SS_within = 8 (df 8)
    assert report["forms"]["paper"]["tests"]["anova"]["statistic"] == pytest.approx(21.0)
    pairs = report["forms"]["paper"]["tests"]["pairwise"]
    assert len(pairs) == 6 and all(p["p_holm"] >= p["p"] for p in pairs)
    first = next(p for p in pairs if (p["a"], p["b"]) == ("hug_td3", "iarl_td3"))
    assert first["hedges_g"] == pytest.approx(-3 * math.sqrt(2 / math.pi))  # d = -3, df = 4


def test_the_code_form_shares_td3_and_hirl_and_the_forms_are_compared(study):
    runs, _ = load_study(study)
    report = study_report(runs, asymptote_fraction=0.2)
    code = report["forms"]["code"]["methods"]
    assert list(code) == ["hug_td3", "hirl_td3", "td3"]
    assert code["td3"]["seeds"] == [0, 1, 2] and code["hirl_td3"]["asymptotic_reward"] == pytest.approx([3.0, 1.0])
    assert code["hug_td3"]["over_td3_pct"] == pytest.approx(100 * (8 - 2) / 2)
    # means 8, 3, 2 (grand 13/3): SS_between = 3 (121 + 16 + 49) / 9 = 62 (df 2), SS_within = 6 (df 6): F = 31
    assert report["forms"]["code"]["tests"]["anova"]["statistic"] == pytest.approx(31.0)
    side = {row["method"]: row for row in report["form_comparison"]}
    assert side["hug_td3"]["over_td3_pct"] == pytest.approx({"paper": 150.0, "code": 300.0})
    test = side["hug_td3"]["code_vs_paper"]  # [7, 8, 9] - [4, 5, 6]: t = 3 / sqrt(1/3 + 1/3), df 4
    assert test["difference"] == pytest.approx(3.0) and test["df"] == pytest.approx(4.0)
    assert test["t"] == pytest.approx(3 / math.sqrt(2 / 3))
    assert test["hedges_g"] == pytest.approx(3 * math.sqrt(2 / math.pi))
    assert side["td3"]["shared"] and "code_vs_paper" not in side["td3"] and "code_vs_paper" not in side["iarl_td3"]


def test_per_participant_results_average_over_seeds(study):
    runs, _ = load_study(study)
    people = study_report(runs)["forms"]["paper"]["methods"]["hug_td3"]["participants"]
    assert [p["id"] for p in people] == [0, 1] and people[0]["runs"] == 3
    assert people[0]["human_share"] == pytest.approx([0.2, 0.1])  # 10, 20, 30 of 100 steps
    assert people[0]["interventions_per_1k_steps"][0] == pytest.approx(1000 * 1 / 100)  # 0, 1, 2 per 100 steps
    assert people[1]["reward_per_step"][0] == pytest.approx(-0.5) and people[1]["miss_prob"] == 0.0
    assert study_report(runs)["forms"]["paper"]["methods"]["iarl_td3"]["participants"] == []


def test_unfinished_runs_are_skipped(study):
    (study / "td3_None_0" / "checkpoints" / "last.pt").unlink()
    runs, skipped = load_study(study)
    assert len(runs) == 14 and len(skipped) == 1 and "td3_None_0" in skipped[0]


def test_the_asymptote_averages_the_last_fraction_of_batches(study):
    runs, _ = load_study(study)
    run = next(r for r in runs if r.method == "hug_td3" and r.form == "paper" and r.seed == 1)
    assert run.asymptotic_reward(0.2) == pytest.approx(5.0)
    assert run.asymptotic_reward(0.4) == pytest.approx(2.5)  # ceil(0.4 * 5) = 2 batches: (0 + 5) / 2
    with pytest.raises(ValueError, match="asymptote_fraction"):
        study_report(runs, asymptote_fraction=0.0)


def test_the_subcommand_writes_the_report_and_the_figures(study, tmp_path, capsys):
    out = tmp_path / "report"
    assert eval_main(["hug-study", str(study), f"out={out}"]) == 0
    text = capsys.readouterr().out
    assert "Welch ANOVA" in text and "## The forms side by side" in text and "## Form: code" in text
    assert "human share of steps" in text and "Per participant" in text
    for name in ("study.md", "study.json", *(f"{m}_{f}.png" for m in ("reward_per_step", "episode_length")
                                              for f in ("paper", "code"))):  # fmt: skip
        assert (out / name).is_file()
    with pytest.raises(SystemExit) as exit_info:
        eval_main(["hug-study", str(tmp_path / "not_there")])
    assert exit_info.value.code == 2


def test_the_study_sweeps_both_forms_with_td3_and_hirl_once():
    with initialize_config_module("codriver.conf", version_base="1.3"):
        study = compose("train", overrides=["+experiment=hug_drl_study"], return_hydra_config=True)
        arms = study.hydra.sweeper.params.study_method.split(",")
        forms = {
            arm: run_form(compose("train", overrides=["+experiment=hug_drl_study", f"study_method={arm}"]))
            for arm in arms
        }
    assert forms == {"hug_td3": "paper", "hug_td3_code": "code", "iarl_td3": "paper", "iarl_td3_code": "code",
                     "hirl_td3": None, "td3": None}  # fmt: skip


def test_the_short_scale_gives_each_participant_one_slot_and_one_update_per_frame():
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=["+experiment=hug_drl_study", "study_scale=short"])
    assert cfg.collector.num_envs == cfg.human.num_participants == 40
    assert cfg.algo.updates_per_batch == cfg.collector.num_envs * cfg.collector.steps_per_env
    assert cfg.total_frames % (cfg.collector.num_envs * cfg.collector.steps_per_env) == 0
