"""summarize_multirun on synthetic Hydra multirun dirs written with MCAPLogger."""

import csv
import json
import math

import numpy as np
import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from codriver.config import register
from codriver.eval.plots import mean_curve
from codriver.eval.summarize import T_INTERVAL_MAX_RUNS, config_label, find_runs, main, summarize_multirun
from codriver.logger import MCAPLogger

register()
T_975 = {1: 12.706205, 2: 4.302653}
"""Student-t 0.975 quantiles for 1 and 2 degrees of freedom (printed t tables)."""

FINAL = {("ppo", 0): 10.0, ("ppo", 1): 12.0, ("ppo", 2): 17.0, ("td3", 0): 3.0, ("td3", 1): 5.0}


def _job(job_dir, overrides, curve, truncate=False):
    (job_dir / ".hydra").mkdir(parents=True)
    (job_dir / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    logger = MCAPLogger("run", job_dir, handle_sigterm=False)
    for step, value in curve:
        logger.log_scalar("eval/return", value, step=step)
        logger.log_scalar("train/loss", -value, step=step)
    logger.shutdown()
    if truncate:  # a run killed before finish(): no summary, no footer
        data = (job_dir / "run.mcap").read_bytes()
        (job_dir / "run.mcap").write_bytes(data[: len(data) - 200])


@pytest.fixture
def multirun(tmp_path):
    root = tmp_path / "multirun" / "2026-12-13" / "10-00-00"
    for num, ((algo, seed), final) in enumerate(FINAL.items()):
        curve = [(1000 * k, final * k / 4) for k in range(5)]  # rises linearly to `final` at 4000 frames
        curve.append((5000, float("nan")))  # a last eval with no finished episode
        _job(root / str(num), [f"algo={algo}", f"seed={seed}"], curve, truncate=(num == 1))
    (root / "9" / ".hydra").mkdir(parents=True)  # a job that died before creating its logger
    (root / "9" / ".hydra" / "overrides.yaml").write_text("- algo=ppo\n- seed=9\n")
    return tmp_path / "multirun"


def test_groups_by_configuration_over_seeds(multirun):
    summary = summarize_multirun(multirun)
    assert [r.config for r in summary.rows] == ["algo=ppo", "algo=td3"]
    ppo, td3 = summary.rows
    assert ppo.n_runs == 3 and sorted(ppo.values) == [10.0, 12.0, 17.0]  # the truncated run is read too
    assert ppo.mean == pytest.approx(13.0) and ppo.std == pytest.approx(math.sqrt(13.0))  # ((9 + 1 + 16) / 2)^0.5
    assert ppo.ci_method == td3.ci_method == "t"  # few seeds: mean +- t_{0.975, n-1} s / sqrt(n)
    half = T_975[2] * math.sqrt(13.0) / math.sqrt(3.0)
    assert (ppo.ci_low, ppo.ci_high) == pytest.approx((13.0 - half, 13.0 + half), rel=1e-6)
    assert td3.mean == pytest.approx(4.0)  # 3 and 5: s = sqrt(2), half-width t_{0.975,1} * sqrt(2) / sqrt(2)
    assert (td3.ci_low, td3.ci_high) == pytest.approx((4.0 - T_975[1], 4.0 + T_975[1]), rel=1e-6)
    assert [why for _, why in summary.skipped] == ["no run.mcap"]
    assert summary.skipped[0][0].endswith("/9")
    assert summarize_multirun(multirun, last_n=2).rows[0].mean == pytest.approx(13.0 * (1 + 0.75) / 2)
    assert summarize_multirun(multirun, "train/loss").rows[1].mean == pytest.approx(-4.0)
    assert "no topic /eval/nothing" in summarize_multirun(multirun, "eval/nothing").skipped[0][1]


def test_writes_table_json_csv_and_learning_curves(multirun, tmp_path, capsys):
    assert main([str(multirun), f"out={tmp_path / 'out'}"]) == 0
    printed = capsys.readouterr().out
    table = printed.splitlines()
    assert table[1].split() == ["configuration", "n", "mean", "std", "95%", "CI", "method"]
    assert table[2].split()[:3] == ["algo=ppo", "3", "13"] and table[3].split()[:3] == ["algo=td3", "2", "4"]
    data = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [c["config"] for c in data["configurations"]] == ["algo=ppo", "algo=td3"]
    assert data["configurations"][0]["mean"] == pytest.approx(13.0) and len(data["runs"]) == 5
    with open(tmp_path / "out" / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows[1]["configuration"] == "algo=td3" and float(rows[1]["mean"]) == pytest.approx(4.0)
    png = (tmp_path / "out" / "learning_curves.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_named_job_dirs_labels_and_single_runs(tmp_path):
    root = tmp_path / "multirun" / "d" / "t"
    _job(root / "algo=ppo,env.lanes=3,seed=0", ["algo=ppo", "+env.lanes=3", "seed=0"], [(0, 1.0), (10, 2.0)])
    _job(root / "seed=1", ["seed=1"], [(0, 5.0)])
    assert [p.name for p in find_runs(tmp_path / "multirun")] == ["algo=ppo,env.lanes=3,seed=0", "seed=1"]
    summary = summarize_multirun(tmp_path / "multirun")
    assert [r.config for r in summary.rows] == ["(defaults)", "+env.lanes=3,algo=ppo"]
    single = summary.rows[0]
    assert single.n_runs == 1 and single.mean == 5.0 and np.isnan(single.std) and np.isnan(single.ci_low)
    assert json.loads(json.dumps(summary.to_dict()))["configurations"][0]["std"] is None
    assert config_label(["seed=3", "algo=td3"], ignore=("seed", "algo")) == "(defaults)"
    with pytest.raises(FileNotFoundError, match="multirun directory"):
        summarize_multirun(tmp_path / "nope")


def test_mean_curve_averages_runs_on_their_common_range():
    steps, mean, std = mean_curve(
        [(np.array([0, 10, 20]), np.array([0.0, 1.0, 2.0])), (np.array([5, 15, 30]), np.array([0.0, 2.0, np.nan]))]
    )
    # common range [5, 15] (run 2's last point is NaN); run 1 at 5 and 15 interpolates to 0.5, 1.5
    assert steps.tolist() == [5, 10, 15]
    np.testing.assert_allclose(mean, [0.25, 1.0, 1.75])
    np.testing.assert_allclose(std, [0.25 * np.sqrt(2), 0.0, 0.25 * np.sqrt(2)])  # ddof 1


def test_many_seeds_use_the_bootstrap_interval(tmp_path):
    root = tmp_path / "multirun"
    for seed in range(T_INTERVAL_MAX_RUNS):
        _job(root / str(seed), [f"seed={seed}"], [(0, float(seed))])
    (row,) = summarize_multirun(root).rows
    assert row.n_runs == T_INTERVAL_MAX_RUNS and row.ci_method == "bootstrap"
    assert row.mean == pytest.approx(4.5) and 0.0 <= row.ci_low < row.mean < row.ci_high <= 9.0


def _hydra_job(sweep_dir, overrides, value):
    """A job dir as codriver-train -m leaves it: named by Hydra's own override dirname (train.yaml's
    exclude keys), with .hydra/{overrides,hydra}.yaml."""
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=overrides, return_hydra_config=True)
    job = sweep_dir / cfg.hydra.job.override_dirname
    _job(job, overrides, [(0, value)])
    OmegaConf.save({"hydra": cfg.hydra}, job / ".hydra" / "hydra.yaml")
    return job


def test_labels_are_the_sweep_folder_names_without_seed(tmp_path):
    sweep = tmp_path / "multirun"
    jobs = [
        _hydra_job(sweep, [*extra, f"seed={seed}", "algo=td3", "eval.episodes=2"], value)
        for seed, extra, value in [
            (0, ["torch_threads=1"], 1.0),
            (1, ["torch_threads=2"], 3.0),
            (2, ["resume=null"], 5.0),
        ]
    ]
    assert [j.name for j in jobs] == [
        "algo=td3,eval.episodes=2,seed=0",
        "algo=td3,eval.episodes=2,seed=1",
        "algo=td3,eval.episodes=2,seed=2",
    ]  # torch_threads, resume: not in the name
    (row,) = summarize_multirun(sweep).rows
    assert row.config == "algo=td3,eval.episodes=2" and row.n_runs == 3 and row.mean == pytest.approx(3.0)
    for run in summarize_multirun(sweep).runs:
        assert run.config == ",".join(item for item in run.run_dir.name.split(",") if not item.startswith("seed="))


def test_one_runs_learning_curve_runs_over_its_wall_time(tmp_path, capsys):
    from mcap.writer import Writer

    from codriver.logger.mcap_logger import SCALAR_SCHEMA
    from codriver.logger.reader import SCALAR_SCHEMA_NAME, scalar_wall_times_s

    run_dir = tmp_path / "outputs" / "run"
    (run_dir / ".hydra").mkdir(parents=True)
    (run_dir / ".hydra" / "overrides.yaml").write_text("- env.track=BrandsHatch.csv\n")
    log_times_s = [100.0, 160.0, 400.0]  # the first message at 100 s, then 60 s and 300 s into the run
    with open(run_dir / "run.mcap", "wb") as f:
        writer = Writer(f)
        writer.start()
        schema_id = writer.register_schema(SCALAR_SCHEMA_NAME, "jsonschema", SCALAR_SCHEMA)
        channel = writer.register_channel("/eval/lap_time_ratio", "json", schema_id)
        for k, (t_s, ratio) in enumerate(zip(log_times_s, [math.nan, 1.6, 1.3])):
            value = None if math.isnan(ratio) else ratio
            data = json.dumps({"step": 1000 * k, "value": value}).encode()
            writer.add_message(channel, log_time=int(t_s * 1e9), publish_time=int(t_s * 1e9), data=data)
        writer.finish()
    np.testing.assert_allclose(scalar_wall_times_s(run_dir / "run.mcap", "/eval/lap_time_ratio"), [0.0, 60.0, 300.0])
    summary = summarize_multirun(run_dir, "eval/lap_time_ratio", x="wall_s")
    (run,) = summary.runs
    np.testing.assert_allclose(run.curve.steps, [0.0, 60.0, 300.0])
    assert run.value == 1.3 and summary.rows[0].config == "env.track=BrandsHatch.csv"
    assert main([str(run_dir), "metric=eval/lap_time_ratio", "x=wall_s", f"out={tmp_path / 'out'}"]) == 0
    assert (tmp_path / "out" / "learning_curves.png").stat().st_size > 5_000
    with pytest.raises(SystemExit):
        main([str(run_dir), "x=hours"])
    assert "x=hours: choose one of frames, wall_s" in capsys.readouterr().err
