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
