"""``codriver-train +experiment=hug_drl human=keyboard`` headless: a held key drives slot 0, every
step of the person reaches run.mcap and the demonstration stream, and the learner's updates run in
the window's idle time (the collected batches only owe them)."""

from __future__ import annotations

import json

import pygame
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from mcap.records import Channel, Message
from omegaconf import OmegaConf, open_dict

from codriver.collectors.demonstrations import load_demonstrations
from codriver.config import register
from codriver.logger.factory import start_logger
from codriver.logger.reader import read_scalars
from codriver.logger.records import RecordStream
from codriver.training import trainer_class
from codriver.window.humans import HUMAN_ACTION_TOPIC

register()
NUM_ENVS, STEPS_PER_ENV, BATCHES = 4, 8, 4


def _compose(overrides):
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=overrides, return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    with open_dict(cfg):
        del cfg["hydra"]
    OmegaConf.resolve(cfg)
    return cfg


def test_keyboard_training_records_every_step_and_learns_between_frames(tmp_path):
    cfg = _compose(
        [
            f"logger.log_dir={tmp_path}",
            "+experiment=hug_drl",
            "human=keyboard",
            "scale=smoke",
            "torch_threads=1",
            f"collector.num_envs={NUM_ENVS}",
            f"collector.steps_per_env={STEPS_PER_ENV}",
            f"total_frames={NUM_ENVS * STEPS_PER_ENV * BATCHES}",
            f"algo.init_random_frames={NUM_ENVS * STEPS_PER_ENV}",
            "algo.batch_size=32",
            "algo.updates_per_batch=4",
            "eval.every_frames=1_000_000",
            "eval.episodes=1",
            "eval.max_steps=20",
            "eval.scenes=0",
            "checkpoint.every_frames=1_000_000",
            "checkpoint.save_replay_buffer=false",
            "obs_norm.init_steps=2",
            "env.road_bank_size=2",
        ]
    )
    trainer = trainer_class(cfg.algo.family)(cfg, tmp_path)
    assert trainer.realtime and trainer.human.window.idle == trainer.learn_until
    trainer.human.window.rate.period_s = 0.25  # room between frames for the learner on a loaded machine
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_UP, mod=0, unicode="", scancode=0))
    logger = start_logger(cfg, tmp_path, resume_step=None)
    try:
        trainer.run(logger)
    finally:
        logger.shutdown()
        trainer.human.window.close()

    steps = STEPS_PER_ENV * BATCHES
    demos, metadata = load_demonstrations(next((tmp_path / "demonstrations").iterdir()))
    assert metadata["input"] == "keyboard" and metadata["driver"] == "person" and demos.batch_size == (steps,)
    assert demos["human", "intervene"].all()  # the key is held throughout
    assert (demos["action"][1:, 1] >= demos["action"][:-1, 1]).all() and demos["action"][-1, 1] == 1.0
    topics, messages = {}, 0
    for record in RecordStream(tmp_path / "run.mcap"):
        if isinstance(record, Channel):
            topics[record.id] = record.topic
        elif isinstance(record, Message) and topics.get(record.channel_id) == HUMAN_ACTION_TOPIC:
            messages += json.loads(record.data)["intervene"]
    assert messages == steps
    owed = 4 * (BATCHES - 1)  # every batch after the random warm-up
    assert 0 < trainer.value_updates == owed - trainer.pending_updates
    assert "/train/loss_qvalue" in read_scalars(tmp_path / "run.mcap")
