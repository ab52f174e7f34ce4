"""The driver's hints written down as they happen: one JSON line per hint (``hints.jsonl`` beside a
session's demonstration stream, flushed at once, so a crash loses none) and, with a run's MCAP logger,
a ``/human/hint`` message. ``load_hints`` reads a file back as (step, hint object) pairs.

A line: ``{"step": <control step>, "source": "mouse" | "hands" | ..., "kind": "AvoidObstacle", "hint":
{<the hint's fields>}, "time_s": <UTC seconds>}``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from codriver.guidance import gestures

HINT_FILE = "hints.jsonl"
HINT_TOPIC = "/human/hint"
HINT_SCHEMA_NAME = "codriver.Hint"
HINT_SCHEMA = json.dumps(
    {
        "title": HINT_SCHEMA_NAME,
        "type": "object",
        "properties": {
            "step": {"type": "integer"},
            "source": {"type": "string"},
            "kind": {"type": "string", "enum": [kind.__name__ for kind in gestures.HINTS]},
            "hint": {"type": "object"},
            "time_s": {"type": "number"},
        },
        "required": ["step", "source", "kind", "hint", "time_s"],
    }
).encode()
_KINDS = {kind.__name__: kind for kind in gestures.HINTS}


def hint_message(hint, step: int, source: str) -> dict:
    """The JSON object of one ``gestures`` hint given at control step ``step`` by ``source``."""
    if type(hint) not in gestures.HINTS:
        raise TypeError(f"not a gestures hint: {hint!r}")
    fields = {name: list(map(list, value)) if name == "points_xy" else value
              for name, value in dataclasses.asdict(hint).items()}  # fmt: skip
    return {"step": int(step), "source": source, "kind": type(hint).__name__, "hint": fields, "time_s": time.time()}


class HintLog:
    """Appends every hint to ``path`` (a JSON-lines file; None: no file) and to ``experiment``'s MCAP
    file (an ``MCAPLogger``'s experiment; None: none); ``hints`` counts what was written."""

    def __init__(self, path: str | Path | None = None, experiment=None) -> None:
        self.path = None if path is None else Path(path)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.touch()  # a session without hints leaves an empty file
        self.experiment = experiment
        self._channel = None if experiment is None else experiment.channel(HINT_TOPIC, HINT_SCHEMA_NAME, HINT_SCHEMA)
        self.hints = 0

    def write(self, hint, step: int, source: str) -> dict:
        message = hint_message(hint, step, source)
        line = json.dumps(message)
        if self.path is not None:  # hints are rare: each one opens, appends and closes the file
            with self.path.open("a", encoding="utf-8") as file:
                file.write(line + "\n")
        if self.experiment is not None:
            self.experiment.write(HINT_TOPIC, self._channel, line.encode())
            self.experiment.flush()
        self.hints += 1
        return message


def load_hints(path: str | Path) -> list[tuple[int, object]]:
    """The (step, hint object) pairs of a ``HintLog`` file, in order; a bad line is an error naming it."""
    out = []
    for number, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        try:
            message = json.loads(line)
            kind = _KINDS[message["kind"]]
            fields = dict(message["hint"])
            if "points_xy" in fields:
                fields["points_xy"] = tuple(map(tuple, fields["points_xy"]))
            out.append((int(message["step"]), kind(**fields)))
        except (ValueError, KeyError, TypeError) as error:
            raise ValueError(f"{path}:{number}: not a hint line ({error}): {line[:80]!r}") from error
    return out
