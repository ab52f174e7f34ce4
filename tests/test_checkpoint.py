"""Checkpoints: atomic writes survive a crash mid-write, RNG round trip, which evaluation is the best,
replay buffer."""

import random

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from codriver.checkpoint import checkpoint_path, load_checkpoint, rng_state, save_checkpoint, set_rng_state
from codriver.training.resume import new_best


def _state(seed: int):
    torch.manual_seed(seed)
    net = torch.nn.Linear(3, 2)
    optim = torch.optim.Adam(net.parameters(), lr=1e-3)
    net(torch.randn(4, 3)).sum().backward()
    optim.step()
    return {"policy": net.state_dict(), "optim": optim.state_dict(), "frames": 1000 * seed}


def _buffer(n: int):
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100))
    if n:
        rb.extend(TensorDict({"obs": torch.arange(n, dtype=torch.float32)[:, None]}, [n]))
    return rb


def test_round_trip(tmp_path):
    state = _state(1)
    path = save_checkpoint(tmp_path, state)
    assert path == tmp_path / "checkpoints" / "last.pt" == checkpoint_path(tmp_path)
    loaded = load_checkpoint(tmp_path)
    assert loaded["frames"] == 1000
    for key, value in state["policy"].items():
        torch.testing.assert_close(loaded["policy"][key], value)
    assert loaded["optim"]["state"][0]["step"] == state["optim"]["state"][0]["step"]


def test_crash_mid_write_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    save_checkpoint(tmp_path, _state(1))
    real_save = torch.save

    def torn_save(obj, f, *args, **kwargs):
        f.write(b"PK\x03\x04 half a zip file")  # partial data reaches the disk, then the process dies
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", torn_save)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(tmp_path, _state(2))
    monkeypatch.setattr(torch, "save", real_save)
    assert load_checkpoint(tmp_path)["frames"] == 1000
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["last.pt"]  # no temp file left


def test_rng_round_trip_reproduces_the_same_numbers(tmp_path):
    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)
    env_gen = torch.Generator().manual_seed(7)
    np.random.normal()  # leaves a cached gaussian in numpy's state
    save_checkpoint(tmp_path, {"rng": rng_state({"env": env_gen})})

    def draw():
        return (
            random.random(),
            np.random.normal(),
            np.random.rand(3).tolist(),
            torch.rand(3).tolist(),
            torch.randint(0, 1000, (3,), generator=env_gen).tolist(),
        )

    first = draw()
    draw()  # the run goes on, then is killed
    set_rng_state(load_checkpoint(tmp_path)["rng"], {"env": env_gen})  # loads with weights_only=True
    assert draw() == first
    with pytest.raises(ValueError, match="do not match"):
        set_rng_state(rng_state({"env": env_gen}), {"other": env_gen})


def test_best_is_a_finite_improvement_evaluated_at_this_checkpoint():
    best, scores = -float("inf"), []
    for frames, value in ((1, 1.0), (2, 3.0), (3, 2.0), (4, float("nan")), (5, 3.0), (6, 4.0)):
        score = new_best({"return": value, "frames": frames}, frames, "eval/return", best)
        scores.append(score)
        best = best if score is None else score
    assert scores == [1.0, 3.0, None, None, None, 4.0]  # strictly better and finite only
    stale = {"return": 9.0, "laps": 2.0, "frames": 6}
    assert new_best(stale, 7, "eval/return", best) is None  # that evaluation was at another frame count
    assert new_best(stale, 6, "eval/laps", 1.0) == 2.0 and new_best(stale, 6, "eval/speed", -1.0) is None


def test_a_minus_sign_makes_the_lowest_value_best():
    best, scores = -float("inf"), []
    for frames, ratio in ((1, float("nan")), (2, 1.8), (3, 1.9), (4, 1.4), (5, 1.4)):
        score = new_best({"lap_time_ratio": ratio, "frames": frames}, frames, "-eval/lap_time_ratio", best)
        scores.append(score)
        best = best if score is None else score
    assert scores == [None, -1.8, None, -1.4, None]  # no lap is never best; a faster lap is


def test_replay_buffer_saved_beside_the_checkpoint_and_replaced_atomically(tmp_path, monkeypatch):
    save_checkpoint(tmp_path, {"frames": 10}, replay_buffer=_buffer(10))
    save_checkpoint(tmp_path, {"frames": 20}, replay_buffer=_buffer(20))
    assert len(list((tmp_path / "checkpoints").glob("last_replay_*"))) == 1  # the older dump is gone
    rb = _buffer(0)
    assert load_checkpoint(tmp_path, replay_buffer=rb)["frames"] == 20
    assert len(rb) == 20 and rb.storage[:20]["obs"].flatten().tolist() == list(range(20))

    failing = _buffer(30)

    def torn_dumps(path):
        (path / "partial").write_bytes(b"x")
        raise OSError("killed mid-dump")

    monkeypatch.setattr(failing, "dumps", torn_dumps)
    with pytest.raises(OSError, match="mid-dump"):
        save_checkpoint(tmp_path, {"frames": 30}, replay_buffer=failing)
    rb = _buffer(0)
    assert load_checkpoint(tmp_path, replay_buffer=rb)["frames"] == 20 and len(rb) == 20
    assert [p.name for p in (tmp_path / "checkpoints").iterdir() if p.name.startswith(".")] == []


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoints in .*none"):
        load_checkpoint(tmp_path)
    save_checkpoint(tmp_path, {"x": 1}, name="best")
    with pytest.raises(FileNotFoundError, match=r"\['best'\]"):
        load_checkpoint(tmp_path, "last")
    with pytest.raises(ValueError, match="without a replay buffer"):
        load_checkpoint(tmp_path, "best", replay_buffer=_buffer(0))
    with pytest.raises(ValueError, match="plain file stem"):
        save_checkpoint(tmp_path, {}, name="../x")
    assert checkpoint_path(tmp_path, "best").is_file() and not checkpoint_path(tmp_path, "last").is_file()
