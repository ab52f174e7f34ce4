"""A person's actions survive a crash: a session killed with SIGKILL mid-run leaves every step it
took in the run's MCAP (``/human/action``) and in the demonstration stream; a row cut short is left
out; the real-time learner spends only the time left in a tick."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import torch
from mcap.records import Channel, Message

from codriver.collectors.demonstration_stream import DemonstrationStream, load_demonstration_stream
from codriver.logger.records import RecordStream
from codriver.training.off_policy import OffPolicyTrainer
from codriver.window.humans import HUMAN_ACTION_TOPIC

SESSION = textwrap.dedent(
    """
    import sys, time, torch, pygame
    from codriver.envs import make_env
    from codriver.keys import AGENT_ACTION
    from codriver.logger.mcap_logger import MCAPLogger
    from codriver.window.humans import live_human

    run_dir, steps = sys.argv[1], int(sys.argv[2])
    env = make_env("overtake", batch_size=1, compile=False)
    human = live_human("keyboard", env, size_px=96, demonstrations_dir=run_dir + "/demonstrations")
    human.window.rate.period_s = 1e-3
    human.attach_run(logger=MCAPLogger("run", run_dir, flush_every_s=3600.0))
    td = env.reset().set(AGENT_ACTION, torch.zeros(1, 2))
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT, mod=0, unicode="", scancode=0))
    for _ in range(steps):
        human.act(td)
    print(human.record.path, flush=True)
    time.sleep(600)
    """
)


def test_a_killed_session_keeps_every_step(tmp_path):
    steps = 6
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy", "PYTHONPATH": os.getcwd()}
    command = [sys.executable, "-c", SESSION, str(tmp_path), str(steps)]
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env=env) as process:
        try:
            stream_dir = process.stdout.readline().strip()
        finally:
            process.send_signal(signal.SIGKILL)
            process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL and stream_dir

    demos, header = load_demonstration_stream(stream_dir)
    steer = torch.tensor([0.1 * k for k in range(1, steps + 1)])  # left held: +0.1 a step at 20 Hz
    assert header["num_frames"] == steps and demos["human", "intervene"].all()
    torch.testing.assert_close(demos["action"][:, 0], steer)

    topics, messages = {}, []
    records = RecordStream(tmp_path / "run.mcap")
    for record in records:
        if isinstance(record, Channel):
            topics[record.id] = record.topic
        elif isinstance(record, Message) and topics.get(record.channel_id) == HUMAN_ACTION_TOPIC:
            messages.append(json.loads(record.data))
    assert not records.finished  # killed: no footer, yet the flushed chunks are all there
    assert [m["step"] for m in messages] == list(range(steps))
    torch.testing.assert_close(torch.tensor([m["action"][0] for m in messages]), steer)


def test_a_torn_row_is_left_out(tmp_path):
    stream = DemonstrationStream(
        tmp_path / "s", {"x": (torch.float32, (3,)), "j": (torch.bool, (1,))}, {"driver": "p", "scenario": "race"}
    )
    for k in range(4):
        stream.append({"x": torch.full((3,), float(k)), "j": torch.tensor([k % 2 == 1])})
    with open(tmp_path / "s" / "x.bin", "ab") as f:  # a crash in the middle of the fifth row
        f.write(b"\x00" * 5)
    demos, header = load_demonstration_stream(tmp_path / "s")
    assert demos.batch_size == (4,) and header["num_frames"] == 4
    assert demos["x"][:, 0].tolist() == [0.0, 1.0, 2.0, 3.0] and demos["j"].squeeze(-1).tolist() == [0, 1, 0, 1]
    with pytest.raises(ValueError, match="x has shape"):
        stream.append({"x": torch.zeros(2), "j": torch.tensor([True])})
    with pytest.raises(FileExistsError):
        DemonstrationStream(tmp_path / "s", {"x": (torch.float32, ())}, {"driver": "p", "scenario": "race"})


class _Counting:
    """An OffPolicyTrainer's learn_until on a stand-in whose gradient step takes 10 ms."""

    learn_until = OffPolicyTrainer.learn_until

    def __init__(self, pending):
        self.pending_updates, self.update_s, self.steps = pending, 0.0, 0

    def gradient_step(self):
        time.sleep(0.01)
        self.steps += 1


def test_learner_spends_only_the_time_left_in_the_tick():
    learner = _Counting(pending=100)
    learner.learn_until(time.monotonic() - 1.0)  # the tick is already due: nothing runs
    assert learner.steps == 0
    learner.learn_until(time.monotonic() + 0.2)
    assert 0 < learner.steps < 100 and learner.pending_updates == 100 - learner.steps
    assert learner.update_s > 0.0
    learner.pending_updates = 3
    learner.learn_until(time.monotonic() + 10.0)  # time to spare: it pays what is owed, no more
    assert learner.pending_updates == 0
