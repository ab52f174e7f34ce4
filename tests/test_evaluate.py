"""codriver-eval: a trained smoke run evaluated on a track CSV (summary, table, plot, scenes),
the scenario check, exported and packaged policies, the help, usage errors, and the summarize /
recover subcommands."""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import math
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf, open_dict
from PIL import Image

from codriver.checkpoint import load_checkpoint, load_policy_file
from codriver.config import EvaluateSchema, conf_dir, register
from codriver.eval.evaluate import (
    ExportArgs,
    RecoverArgs,
    command_line_env_fields,
    main,
    policy_file,
)
from codriver.eval.hug_study import StudyArgs as HugStudyArgs
from codriver.eval.report import aligned_table, format_number
from codriver.eval.summarize import SummarizeArgs
from codriver.eval.tor_pipeline import StudyArgs as TorStudyArgs
from codriver.logger.reader import read_messages, read_scalars, schema_names
from codriver.train import run

register()
RADIUS_M = 60.0


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """A smoke PPO run directory as codriver-train leaves it (config in .hydra/)."""
    run_dir = tmp_path_factory.mktemp("run")
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose(
            "train",
            overrides=[
                "+experiment=smoke",
                "torch_threads=1",
                "total_frames=1024",
                "eval.episodes=1",
                "eval.max_steps=50",
            ],
            return_hydra_config=True,
        )
    HydraConfig.instance().set_config(cfg)
    with open_dict(cfg):
        del cfg["hydra"]
    (run_dir / ".hydra").mkdir()
    OmegaConf.save(cfg, run_dir / ".hydra" / "config.yaml")
    (run_dir / ".hydra" / "overrides.yaml").write_text("- +experiment=smoke\n- seed=0\n")
    run(cfg, run_dir)
    return run_dir


@pytest.fixture(scope="module")
def circle_csv(tmp_path_factory) -> Path:
    """A closed circular track of radius RADIUS_M, 10 m wide, in the x_m,y_m,w_tr_right_m,w_tr_left_m format."""
    path = tmp_path_factory.mktemp("tracks") / "circle.csv"
    angle = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
    rows = ["# x_m,y_m,w_tr_right_m,w_tr_left_m"]
    rows += [f"{RADIUS_M * np.cos(a):.4f},{RADIUS_M * np.sin(a):.4f},5.0,5.0" for a in angle]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_evaluate_on_a_track_csv_writes_summary_table_plot_and_scenes(trained_run, circle_csv, tmp_path, capsys):
    out = tmp_path / "eval"
    main(
        [
            f"checkpoint={trained_run}",
            "env=race",
            f"track={circle_csv}",
            "episodes=3",
            "max_steps=40",
            "which=last",
            "scenes=2",
            f"out={out}",
        ]
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 3 and summary["frames"] == 1024 and summary["track"] == str(circle_csv)
    assert len(summary["per_episode"]["return"]) == 3
    assert summary["per_episode"]["length"] == [40.0, 40.0, 40.0] or any(summary["per_episode"]["finished"])
    assert math.isclose(summary["mean"]["track_length"], 2 * math.pi * RADIUS_M, rel_tol=0.01)
    assert "| return |" in (out / "summary.md").read_text()
    printed = capsys.readouterr().out.splitlines()
    header = next(i for i, line in enumerate(printed) if line.split() == ["metric", "mean", "min", "max"])
    table = [line for line in printed[header:] if not line.startswith("wrote")]  # "wrote <out>" is as long as tmp_path
    rows = {line.split()[0]: line.split()[1:] for line in table[1:]}
    returns = summary["per_episode"]["return"]
    assert rows["return"] == [
        format_number(summary["mean"]["return"]),
        format_number(min(returns)),
        format_number(max(returns)),
    ]
    assert set(rows) == set(summary["mean"]) and max(len(line) for line in table) < 80
    assert (out / "episodes.png").stat().st_size > 10_000
    schemas = schema_names(out / "episodes.mcap")
    assert schemas["/eval/vehicles"][0] == "foxglove.SceneUpdate"


def test_evaluation_films_its_first_episodes_as_gifs_and_compressed_images(trained_run, circle_csv, tmp_path):
    out = tmp_path / "eval"
    main(
        [
            f"checkpoint={trained_run}",
            "env=race",
            f"track={circle_csv}",
            "episodes=3",
            "max_steps=30",
            "which=last",
            "scenes=1",
            "video_episodes=2",
            "video_stride=4",
            "video_size_px=64",
            f"out={out}",
        ]
    )
    lengths = json.loads((out / "summary.json").read_text())["per_episode"]["length"]
    frames = [math.ceil(length / 4) for length in lengths[:2]]
    for i in range(2):
        with Image.open(out / f"episode_{i}.gif") as gif:
            durations = []
            for k in range(gif.n_frames):  # a car at rest repeats a frame, which the GIF stores once
                gif.seek(k)
                durations.append(gif.info["duration"])
            assert gif.size == (64, 64) and sum(durations) == 200 * frames[i]  # 4 steps of 50 ms a frame
    assert not (out / "episode_2.gif").exists()
    messages = read_messages(out / "video.mcap", "/eval/camera")
    assert schema_names(out / "video.mcap")["/eval/camera"][0] == "foxglove.CompressedImage"
    assert len(messages) == sum(frames)
    image = Image.open(io.BytesIO(base64.b64decode(messages[-1][1]["data"])))
    assert (messages[-1][1]["format"], image.format, image.size) == ("png", "PNG", (64, 64))
    # episode 0 starts at the scene file's first step, 4 control periods (0.05 s) per frame
    (t_scene, _), *_ = read_messages(out / "episodes.mcap", "/eval/ego")
    assert messages[0][0] == t_scene and messages[1][0] - messages[0][0] == 200_000_000


def test_default_output_dir_is_inside_the_run(trained_run):
    main([f"checkpoint={trained_run}", "episodes=1", "max_steps=20", "scenes=0"])
    out = trained_run / "eval" / "heldout_best"
    assert (out / "summary.json").is_file() and not (out / "episodes.mcap").exists()


def test_env_fields_on_the_command_line_reach_the_evaluation_env(trained_run, circle_csv, tmp_path):
    out = tmp_path / "eval"
    main(
        [
            f"checkpoint={trained_run}",
            "env=race",
            "env.max_time_s=1.0",
            f"track={circle_csv}",
            "episodes=1",
            "max_steps=40",
            "scenes=0",
            f"out={out}",
        ]
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["per_episode"]["length"] == [20.0]  # 1 s at 20 Hz, not the run's 300 s limit


def test_command_line_env_fields_are_the_top_level_env_keys():
    overrides = [
        "env=race",
        "env.compile=false",
        "+env.vehicle_params.mass_kg=900",
        "env.vehicle_params.x=1",
        "track=a.csv",
        "eval.env_overrides.heldout=true",
    ]
    assert command_line_env_fields(overrides) == ["compile", "vehicle_params"]


def test_wrong_scenario_is_refused_naming_both(trained_run, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([f"checkpoint={trained_run}", "env=tor", "episodes=1", f"out={tmp_path}"])
    assert "env=tor: the policy was trained on env=race" in capsys.readouterr().err


def test_missing_checkpoint_names_the_path(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([f"checkpoint={tmp_path}", f"out={tmp_path}"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and f"{tmp_path}/.hydra/config.yaml does not exist" in err
    assert len(err.strip().splitlines()) == 1


def test_no_checkpoint_is_a_one_line_usage_error_with_an_example(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["episodes=1"])
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and len(err.splitlines()) == 1
    assert err.startswith("codriver-eval: error: checkpoint= is missing") and "e.g. codriver-eval checkpoint=" in err
    assert "Traceback" not in err


def test_an_exported_policy_evaluates_like_its_run(trained_run, circle_csv, tmp_path, capsys):
    assert main(["export", str(trained_run), f"out={tmp_path / 'policy.pt'}", "which=last"]) == 0
    exported = tmp_path / "policy.pt"
    assert f"wrote {exported}" in capsys.readouterr().out
    assert exported.stat().st_size < 1_000_000
    state, saved = load_policy_file(exported), load_checkpoint(trained_run, "last")
    assert set(state) == {"format", "policy", "obs_norm", "frames", "checkpoint", "config"}
    assert all(torch.equal(state["policy"][k], saved["policy"][k]) for k in saved["policy"])
    args = [f"track={circle_csv}", "episodes=2", "max_steps=40", "scenes=0", "which=last"]
    from_run = main([f"checkpoint={trained_run}", *args, f"out={tmp_path / 'a'}"])
    from_file = main([f"checkpoint={exported}", *args, f"out={tmp_path / 'b'}"])
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("a", "b"))
    assert from_run is None and from_file is None
    assert a["per_episode"] == b["per_episode"] and b["frames"] == 1024 and b["which"] == "last"
    with pytest.raises(ValueError, match="not an exported policy"):
        load_policy_file(trained_run / "checkpoints" / "last.pt")


def _help(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def _documented_keys(text: str) -> set[str]:
    """The ``key=`` words that start a line of a help text."""
    return {m.group(1) for m in re.finditer(r"^\s+\+?([\w./]+)=\S*\s", text, re.MULTILINE)}


def test_help_lists_every_evaluation_key_group_option_and_subcommand(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["codriver-eval"])
    text = _help(["--help"], capsys)
    fields = {f.name for f in dataclasses.fields(EvaluateSchema)} - {"env"}
    assert fields <= _documented_keys(text), fields - _documented_keys(text)
    scenarios = sorted(p.stem for p in (Path(conf_dir()) / "env").glob("*.yaml"))
    assert all(re.search(rf"^\s+env={s}\s+\S", text, re.MULTILINE) for s in scenarios)
    for subcommand in ("summarize <multirun dir>", "recover <file.mcap>", "export <run dir>"):
        assert f"codriver-eval {subcommand}" in text
    assert "schema" not in text and "algo=" not in text  # no internal group, not the training help


SUBCOMMAND_ARGS = [
    ("summarize", SummarizeArgs, "dir"),
    ("hug-study", HugStudyArgs, "dir"),
    ("tor-study", TorStudyArgs, "participants"),
    ("recover", RecoverArgs, "file"),
    ("export", ExportArgs, "run"),
]


@pytest.mark.parametrize("command,schema,positional", SUBCOMMAND_ARGS)
def test_subcommand_help_lists_its_keys(command, schema, positional, capsys):
    text = _help([command, "--help"], capsys)
    assert text.startswith(f"usage: codriver-eval {command} <")
    keys = {f.name for f in dataclasses.fields(schema)} - {positional}
    assert keys <= _documented_keys(text), keys - _documented_keys(text)


@pytest.mark.parametrize(
    "argv,message",
    [
        (["summarize"], "dir is missing"),
        (["summarize", "a", "b"], "one dir expected, got 2: a b"),
        (["summarize", "/nowhere", "metrc=x"], "unknown key metrc"),
        (["summarize", "/nowhere", "last_n=two"], "last_n"),
        (["recover", "/nowhere.mcap"], "/nowhere.mcap is not a file"),
        (["export", "/nowhere"], "out is missing"),
        (["export", "/nowhere", "out=a.pt"], "/nowhere/.hydra/config.yaml"),
    ],
)
def test_subcommand_usage_errors_are_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and len(err.splitlines()) == 1 and message in err
    assert f"e.g. codriver-eval {argv[0]} " in err


def test_format_number_and_aligned_table():
    assert [format_number(x) for x in (101.0, 3294.5488, 0.0636395, -9.99047, 1.234e-5, math.nan, -0.5)] == [
        "101",
        "3294.5",
        "0.06364",
        "-9.99",
        "1.234e-05",
        "nan",
        "-0.5",
    ]
    table = aligned_table(("metric", "value"), [("return", "-9.99"), ("lap_time_s", "nan")]).splitlines()
    assert table == ["metric      value", "return      -9.99", "lap_time_s    nan"]


def test_summarize_subcommand_tables_a_multirun(trained_run, tmp_path):
    multirun = tmp_path / "multirun"
    for seed in (0, 1):
        job = multirun / f"seed={seed}"
        shutil.copytree(trained_run, job, ignore=shutil.ignore_patterns("checkpoints", "eval"))
        (job / ".hydra" / "overrides.yaml").write_text(f"- +experiment=smoke\n- seed={seed}\n")
    assert main(["summarize", str(multirun), "metric=eval/return"]) == 0
    table = json.loads((multirun / "summary.json").read_text())
    assert [c["n_runs"] for c in table["configurations"]] == [2]


def test_recover_subcommand_salvages_a_cut_file(trained_run, tmp_path, capsys):
    whole = (trained_run / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[: len(whole) * 3 // 4])
    assert main(["recover", str(cut), f"out={tmp_path / 'fixed.mcap'}"]) == 0
    assert "cut short" in capsys.readouterr().out
    read_scalars(tmp_path / "fixed.mcap")  # a finished, readable file


def test_episode_metrics_keep_the_first_episode_and_expand_tor_codes():
    from tensordict import TensorDict

    from codriver.envs import OUTCOMES
    from codriver.eval.metrics import episode_metrics

    done = torch.tensor([[0, 0, 1, 0, 1], [0, 0, 0, 0, 0]], dtype=torch.bool)[..., None]
    reward = torch.tensor([[1.0, 2.0, 3.0, 100.0, 100.0], [1.0, 1.0, 1.0, 1.0, 1.0]])[..., None]
    outcome = torch.full((2, 5, 1), OUTCOMES.index("running"))
    outcome[0, 2] = OUTCOMES.index("reached_end")
    rollout = TensorDict(
        {
            "next": {
                "done": done,
                "terminated": torch.zeros_like(done),
                "reward": reward,
                "info": {"outcome": outcome, "laps": torch.zeros(2, 5, 1)},
            }
        },
        [2, 5],
    )
    m = episode_metrics(rollout)
    assert m["return"].tolist() == [6.0, 5.0] and m["length"].tolist() == [3.0, 5.0]
    assert m["finished"].tolist() == [1.0, 0.0]
    assert m["outcome_reached_end"].tolist() == [1.0, 0.0] and m["outcome_running"].tolist() == [0.0, 1.0]
    assert m["lap_completed"].tolist() == [0.0, 0.0]


def test_episode_metrics_name_the_event_that_ended_each_episode():
    from tensordict import TensorDict

    from codriver.envs.rewards import RACE_EVENTS
    from codriver.eval.metrics import episode_metrics

    done = torch.tensor([[0, 1, 0], [0, 0, 0]], dtype=torch.bool)[..., None]
    terms = {event: torch.zeros(2, 3, 1) for event in RACE_EVENTS}
    terms["off_track"][0, 1] = 1.0  # ends episode 0
    terms["stalled"][0, 2] = 1.0  # after the first episode: not counted
    terms["stalled"][1, 2] = 1.0  # slot 1 never finished: its last step is no end event
    rollout = TensorDict(
        {"next": {"done": done, "terminated": done.clone(), "reward": torch.zeros(2, 3, 1), "reward_terms": terms}},
        [2, 3],
    )
    m = episode_metrics(rollout)
    assert m["ended_off_track"].tolist() == [1.0, 0.0]
    assert m["ended_stalled"].tolist() == [0.0, 0.0]
    assert m["ended_turning_back"].tolist() == [0.0, 0.0]


def test_race_events_are_the_listed_ones():
    from codriver.envs.rewards import RACE_EVENTS, race_events

    z = torch.zeros(2)
    events = race_events(z, z, z, z.long(), z, off_track_limit=1.2, backwards_speed_mps=0.5, low_progress_steps=500)
    assert tuple(events) == RACE_EVENTS


def test_the_packaged_policy_rebuilds_a_deterministic_finite_policy(tmp_path):
    from torchrl.envs import ExplorationType, set_exploration_type

    from codriver.eval.evaluate import build_policy, evaluation_env, load_run
    from codriver.pretrained import PRETRAINED, PRETRAINED_DIR

    path = policy_file("pretrained")
    assert path == PRETRAINED_DIR / PRETRAINED["pretrained"] and 0 < path.stat().st_size < 1_000_000
    run_cfg, state = load_run("pretrained", "best")
    cfg = OmegaConf.merge(
        OmegaConf.structured(EvaluateSchema),
        {"checkpoint": "pretrained", "track": "sprint", "episodes": 3, "env_overrides": {"compile": False}},
    )
    env = evaluation_env(cfg, run_cfg, state, torch.device("cpu"))
    policy = build_policy(
        run_cfg,
        state,
        int(env.observation_spec["observation"].shape[-1]),
        env.action_spec_unbatched,
        torch.device("cpu"),
    )
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        first, second = (policy(td.clone())["action"] for _ in range(2))
    assert first.shape == (3, *env.action_spec_unbatched.shape) and torch.isfinite(first).all()
    assert torch.equal(first, second) and first.abs().max() > 0


def test_the_eval_cli_resolves_the_packaged_policy_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    main(
        [
            "checkpoint=pretrained",
            "track=sprint",
            "episodes=1",
            "max_steps=30",
            "scenes=0",
            "video_episodes=0",
            "+env_overrides.compile=false",
        ]
    )
    shipped = policy_file("pretrained")
    summary = json.loads((tmp_path / "eval" / f"{shipped.stem}_sprint" / "summary.json").read_text())
    assert summary["checkpoint"] == "pretrained" and summary["frames"] == load_policy_file(shipped)["frames"]
    assert all(math.isfinite(r) for r in summary["per_episode"]["return"])


def test_analysis_writes_the_lap_figures_tables_and_foxglove_panels(trained_run, circle_csv, tmp_path, capsys):
    jsonschema = pytest.importorskip("jsonschema", reason="the test extra validates the Foxglove messages")
    from codriver.eval.lap_panels import LAP_SAMPLE_SCHEMA, LAP_TOPIC, LINES_TOPIC
    from codriver.logger.foxglove_schemas import SCENE_UPDATE, schema

    out = tmp_path / "eval"
    argv = [f"checkpoint={trained_run}", "env=race", f"track={circle_csv}", "episodes=2", "max_steps=60"]
    main([*argv, "which=last", "scenes=0", "video_episodes=0", "analysis=true", f"out={out}"])
    assert (out / "lap_analysis_circle.png").stat().st_size > 20_000
    (analysis,) = json.loads((out / "lap_analysis.json").read_text())  # both episodes drive the one circle
    summary = json.loads((out / "summary.json").read_text())
    assert analysis["episode"] == 0
    assert analysis["reference_lap_time_s"] == pytest.approx(summary["reference_lap_time_s"], rel=1e-5)
    assert analysis["length_m"] == pytest.approx(2 * math.pi * RADIUS_M, rel=0.01)
    assert [row["sector"] for row in analysis["sectors"]] == [1, 2, 3]
    assert "| sector | time | reference | loss |" in (out / "lap_analysis.md").read_text()
    assert "| sector | time | reference | loss |" in capsys.readouterr().out
    samples = read_messages(out / "lap_analysis.mcap", LAP_TOPIC)
    assert len(samples) == summary["per_episode"]["length"][0]
    for _, sample in samples:
        jsonschema.validate(sample, json.loads(LAP_SAMPLE_SCHEMA))
    for _, update in read_messages(out / "lap_analysis.mcap", LINES_TOPIC):
        jsonschema.validate(update, schema(SCENE_UPDATE))
    layout = json.loads((out / "lap_analysis.layout.json").read_text())

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(layout["configById"])
