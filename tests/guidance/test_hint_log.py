"""The hint log: each hint one JSON line that reads back as the same hint object, valid under its own
JSON schema (the MCAP channel's), and a bad line is an error naming the file and line."""

from __future__ import annotations

import json

import pytest

from codriver.guidance import gestures
from codriver.guidance.hint_log import HINT_SCHEMA, HintLog, load_hints


def test_hints_round_trip_through_the_file(tmp_path):
    jsonschema = pytest.importorskip("jsonschema", reason="the schema check needs jsonschema (the test extra)")
    log = HintLog(tmp_path / "run" / "hints.jsonl")
    assert load_hints(log.path) == []  # the file exists from the start
    sketch = gestures.Trajectory(tuple((float(i), 0.5 * i) for i in range(6)), slot=0)
    given = [(3, gestures.AvoidObstacle(90.0, 1.75, slot=0)), (7, sketch), (9, gestures.LaneChange(-1))]
    for step, hint in given:
        jsonschema.validate(log.write(hint, step, "mouse"), json.loads(HINT_SCHEMA))
    assert load_hints(log.path) == given and log.hints == 3
    with log.path.open("a") as file:
        file.write('{"step": 1, "kind": "Wave"}\n')
    with pytest.raises(ValueError, match=r"hints.jsonl:4: not a hint line"):
        load_hints(log.path)
    with pytest.raises(TypeError, match="not a gestures hint"):
        log.write("left", 0, "mouse")


def test_hints_reach_the_runs_mcap(tmp_path):
    from mcap.records import Channel, Message

    from codriver.guidance.hint_log import HINT_TOPIC
    from codriver.logger.mcap_logger import MCAPLogger
    from codriver.logger.records import RecordStream

    logger = MCAPLogger("run", str(tmp_path))
    log = HintLog(experiment=logger.experiment)
    log.write(gestures.Destination(70.5, 1.75, slot=0), 4, "mouse")
    log.write(gestures.SpeedUp(), 5, "hands")
    logger.experiment.finish()
    topics, messages = {}, []
    for record in RecordStream(tmp_path / "run.mcap"):
        if isinstance(record, Channel):
            topics[record.id] = record.topic
        elif isinstance(record, Message) and topics.get(record.channel_id) == HINT_TOPIC:
            messages.append(json.loads(record.data))
    expected = [(4, "mouse", "Destination"), (5, "hands", "SpeedUp")]
    assert [(m["step"], m["source"], m["kind"]) for m in messages] == expected
    assert messages[0]["hint"] == {"x_m": 70.5, "y_m": 1.75, "slot": 0}
