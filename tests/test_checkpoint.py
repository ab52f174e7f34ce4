"""Checkpoints: atomic writes survive a crash mid-write, RNG round trip, best/last, replay buffer."""

import random

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from codriver.checkpoint import (Checkpointer, checkpoint_path, has_checkpoint, load_checkpoint, rng_state,
                                 save_checkpoint, set_rng_state)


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
        return (random.random(), np.random.normal(), np.random.rand(3).tolist(), torch.rand(3).tolist(),
                torch.randint(0, 1000, (3,), generator=env_gen).tolist())

    first = draw()
    draw()  # the run goes on, then is killed
    set_rng_state(load_checkpoint(tmp_path)["rng"], {"env": env_gen})  # loads with weights_only=True
    assert draw() == first
    with pytest.raises(ValueError, match="do not match"):
        set_rng_state(rng_state({"env": env_gen}), {"other": env_gen})


def test_best_and_last(tmp_path):
    ckpt = Checkpointer(tmp_path)
    assert [ckpt.save(_state(k), metric=m) for k, m in ((1, 1.0), (2, 3.0), (3, 2.0), (4, float("nan")))] == \
        [True, True, False, False]
    assert load_checkpoint(tmp_path, "last")["frames"] == 4000
    best = load_checkpoint(tmp_path, "best")
    assert (best["frames"], best["best_metric"]) == (2000, 3.0)
    resumed = Checkpointer(tmp_path)
    assert resumed.best_metric == 3.0 and not resumed.save(_state(5), metric=2.5)
    lower = Checkpointer(tmp_path / "min", mode="min")
    assert [lower.save({"x": k}, metric=m) for k, m in enumerate((5.0, 6.0, 4.0))] == [True, False, True]
    assert load_checkpoint(tmp_path / "min", "best")["x"] == 2
    assert ckpt.save(_state(6)) is False  # no metric: last only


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
    assert has_checkpoint(tmp_path, "best") and not has_checkpoint(tmp_path, "last")
