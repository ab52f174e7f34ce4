"""recover_mcap: a writer killed by SIGKILL keeps every message written before its last flush."""

import subprocess
import sys
import textwrap

import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader

from codriver.logger import MCAPLogger, read_metadata, read_scalars
from codriver.logger.records import RecordStream
from codriver.logger.recover import main, recover_mcap

_KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys
    from codriver.logger import MCAPLogger
    logger = MCAPLogger("run", sys.argv[1], flush_every_s=3600, chunk_size=4096)
    logger.log_hparams({"algo": "ppo"})
    for k in range(3000):  # many chunks: most close on their own, the last by the flush
        logger.log_scalar("train/loss", float(k), step=k)
        if k % 7 == 0:
            logger.log_scalar("eval/return", -float(k), step=k)
    logger.flush()
    for k in range(3000, 3100):  # written after the last flush: may be lost, nothing else
        logger.log_scalar("train/loss", float(k), step=k)
    os.kill(os.getpid(), signal.SIGKILL)
""")


def test_killed_writer_is_recovered_with_every_flushed_message(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(tmp_path)], capture_output=True, timeout=60)
    assert proc.returncode == -9, proc.stderr.decode()
    killed = tmp_path / "run.mcap"
    with open(killed, "rb") as f, pytest.raises(McapError):
        make_reader(f).get_summary()  # no footer: the seeking reader cannot open it

    report = recover_mcap(killed, tmp_path / "fixed.mcap")
    assert not report.source_finished
    with open(tmp_path / "fixed.mcap", "rb") as f:
        stats = make_reader(f).get_summary().statistics  # finished and indexed
    assert stats.message_count == report.messages
    scalars = read_scalars(tmp_path / "fixed.mcap")
    loss_steps = scalars["/train/loss"].steps.tolist()
    assert loss_steps[:3000] == list(range(3000))  # every message before the flush, in order
    assert loss_steps == list(range(len(loss_steps))) and len(loss_steps) <= 3100
    assert scalars["/eval/return"].steps.tolist() == list(range(0, 3000, 7))
    assert read_metadata(tmp_path / "fixed.mcap")["hparams"] == {"algo": "ppo"}


def test_truncated_file_recovers_a_prefix_of_its_messages(tmp_path):
    logger = MCAPLogger("run", tmp_path, chunk_size=2048)
    for k in range(2000):
        logger.log_scalar("train/loss", float(k), step=k)
    logger.shutdown()
    data = (tmp_path / "run.mcap").read_bytes()
    recovered_counts = []
    for cut in (len(data) // 5, len(data) // 2, len(data) - 100):
        (tmp_path / "cut.mcap").write_bytes(data[:cut])
        report = recover_mcap(tmp_path / "cut.mcap", tmp_path / "out.mcap")
        assert not report.source_finished and report.stopped_by is not None
        steps = read_scalars(tmp_path / "out.mcap").get("/train/loss")
        n = 0 if steps is None else len(steps.steps)
        assert n == 0 or steps.steps.tolist() == list(range(n))
        recovered_counts.append(n)
    assert 0 < recovered_counts[0] < recovered_counts[1] < recovered_counts[2] <= 2000


def test_finished_file_and_in_place_recovery(tmp_path):
    logger = MCAPLogger("run", tmp_path)
    for k in range(10):
        logger.log_scalar("a", float(k), step=k)
    logger.shutdown()
    path = tmp_path / "run.mcap"
    before = read_scalars(path)["/a"]
    report = recover_mcap(path, path)
    assert report.source_finished and report.stopped_by is None and report.messages == 10
    after = read_scalars(path)["/a"]
    assert after.steps.tolist() == before.steps.tolist() and after.values.tolist() == before.values.tolist()
    assert RecordStream(path).path == path and not list(tmp_path.glob(".*.tmp"))


def test_not_an_mcap_file(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"hello world")
    with pytest.raises(ValueError, match="not an MCAP file"):
        recover_mcap(tmp_path / "x.mcap", tmp_path / "y.mcap")
    with pytest.raises(FileNotFoundError):
        recover_mcap(tmp_path / "missing.mcap", tmp_path / "y.mcap")


def test_command_line(tmp_path, capsys):
    logger = MCAPLogger("run", tmp_path)
    logger.log_scalar("a", 1.0)
    logger.shutdown()
    assert main([str(tmp_path / "run.mcap")]) == 0
    assert "1 messages" in capsys.readouterr().out
    assert read_scalars(tmp_path / "run.recovered.mcap")["/a"].values.tolist() == [1.0]
