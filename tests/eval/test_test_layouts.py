"""The study's test-layout evaluation: a tiny overtaking run evaluated on two layouts, each
summary written where ``codriver-eval hug-study`` reads it, the figure only when asked for."""

import json

from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf, open_dict

from codriver.config import register
from codriver.eval.test_layouts import evaluate_layouts, layout_summary_path
from codriver.train import run

register()


def test_each_layout_writes_its_summary_and_plots_only_when_asked(tmp_path):
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose(
            "train",
            overrides=["+experiment=smoke", "env=overtake", "algo=td3", "torch_threads=1", "total_frames=256",
                       "collector.num_envs=2", "eval.episodes=1", "eval.max_steps=10", "env.road_bank_size=2"],
            return_hydra_config=True,
        )  # fmt: skip
    HydraConfig.instance().set_config(cfg)
    with open_dict(cfg):
        del cfg["hydra"]
    (tmp_path / ".hydra").mkdir()
    OmegaConf.save(cfg, tmp_path / ".hydra" / "config.yaml")
    run(cfg, tmp_path)
    evaluate_layouts(tmp_path, ["test2"], episodes=1, max_steps=10, seed=0, plots=False)
    records = evaluate_layouts(tmp_path, ["test5"], episodes=1, max_steps=10, seed=0)
    for layout in ("test2", "test5"):
        summary = json.loads(layout_summary_path(tmp_path, layout).read_text())
        assert summary["episodes"] == 1 and summary["max_steps"] == 10 and "reached_end" in summary["mean"]
    assert records["test5"]["mean"] == json.loads(layout_summary_path(tmp_path, "test5").read_text())["mean"]
    assert not (tmp_path / "eval" / "test2" / "episodes.png").exists()
    assert (tmp_path / "eval" / "test5" / "episodes.png").is_file()
