"""``codriver-eval hug-study``: a synthetic study multirun read back into the Hug-DRL comparison, with
hand-computed asymptotic rewards, % over TD3, F statistic, intervention and success rates."""

import json
import math

import pytest

from codriver.config import register
from codriver.eval.evaluate import main as eval_main
from codriver.eval.hug_study import load_study, study_report
from codriver.logger import MCAPLogger

register()
ASYMPTOTE = {"td3": [1.0, 2.0, 3.0], "hug_td3": [4.0, 5.0, 6.0], "iarl_td3": [7.0, 8.0, 9.0]}
"""The last reward per step of each seed's run; the earlier batches hold 0."""


def _job(job_dir, method, seed, final, success):
    (job_dir / ".hydra").mkdir(parents=True)
    (job_dir / ".hydra" / "overrides.yaml").write_text(f"- study_method={method}\n- seed={seed}\n")
    (job_dir / ".hydra" / "config.yaml").write_text(f"seed: {seed}\nalgo:\n  name: {method}\n")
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
    for method, finals in ASYMPTOTE.items():
        for seed, final in enumerate(finals):
            _job(root / f"{method}_{seed}", method, seed, final, success=0.5 if seed == 0 else 1.0)
    return root


def test_the_report_holds_the_hand_computed_comparison(study):
    runs, skipped = load_study(study)
    assert not skipped and len(runs) == 9
    report = study_report(runs, asymptote_fraction=0.2)  # the last of 5 batches
    methods = report["methods"]
    assert list(methods) == ["hug_td3", "iarl_td3", "td3"]  # the paper's order
    assert methods["td3"]["asymptotic_reward"] == pytest.approx([2.0, 1.0])
    assert methods["hug_td3"]["over_td3_pct"] == pytest.approx(100 * (5 - 2) / 2)
    assert methods["iarl_td3"]["over_td3_pct"] == pytest.approx(100 * (8 - 2) / 2)
    assert methods["td3"]["over_td3_pct"] is None and methods["hug_td3"]["paper_over_td3_pct"] == 31.9
    assert methods["hug_td3"]["reward_per_step"][0] == pytest.approx(5.0 / 5)  # the mean of 0, 0, 0, 0, 5 ... per seed
    assert methods["hug_td3"]["episode_length"][0] == pytest.approx(30.0)
    assert methods["hug_td3"]["interventions_per_1k_steps"][0] == pytest.approx(1000 * 10 / 640)
    assert methods["hug_td3"]["guided_share"][0] == pytest.approx(0.2)  # (0 + 0.1 + 0.2 + 0.3 + 0.4) / 5
    assert math.isnan(methods["td3"]["interventions_per_1k_steps"][0])
    assert methods["td3"]["layouts"]["test1"]["success"][0] == pytest.approx((0.5 + 1 + 1) / 3)
    # SS_between = 54 (df 2), SS_within = 6 (df 6): F = 27
    assert report["tests"]["anova"]["statistic"] == pytest.approx(27.0)
    pairs = report["tests"]["pairwise"]
    assert len(pairs) == 3 and all(p["p_holm"] >= p["p"] for p in pairs)
    first = next(p for p in pairs if (p["a"], p["b"]) == ("hug_td3", "iarl_td3"))
    assert first["hedges_g"] == pytest.approx(-3 * math.sqrt(2 / math.pi))  # d = -3, df = 4


def test_unfinished_runs_are_skipped(study):
    (study / "td3_0" / "checkpoints" / "last.pt").unlink()
    runs, skipped = load_study(study)
    assert len(runs) == 8 and len(skipped) == 1 and "td3_0" in skipped[0]


def test_the_asymptote_averages_the_last_fraction_of_batches(study):
    runs, _ = load_study(study)
    run = next(r for r in runs if r.method == "hug_td3" and r.seed == 1)
    assert run.asymptotic_reward(0.2) == pytest.approx(5.0)
    assert run.asymptotic_reward(0.4) == pytest.approx(2.5)  # ceil(0.4 * 5) = 2 batches: (0 + 5) / 2
    with pytest.raises(ValueError, match="asymptote_fraction"):
        study_report(runs, asymptote_fraction=0.0)


def test_the_subcommand_writes_the_report_and_the_figures(study, tmp_path, capsys):
    out = tmp_path / "report"
    assert eval_main(["hug-study", str(study), f"out={out}"]) == 0
    assert "Welch ANOVA" in capsys.readouterr().out
    for name in ("study.md", "study.json", "reward_per_step.png", "episode_length.png"):
        assert (out / name).is_file()
    with pytest.raises(SystemExit) as exit_info:
        eval_main(["hug-study", str(tmp_path / "not_there")])
    assert exit_info.value.code == 2
