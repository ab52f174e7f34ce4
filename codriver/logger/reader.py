"""Read codriver MCAP files back: scalar series, metadata, attachments.

Every reader here streams the file record by record, so it works on a finished file, on a file
that is still being written, and on a file cut short by a kill (it stops at the torn tail).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from typing import NamedTuple

import numpy as np
from mcap.records import Attachment, Channel, McapRecord, Message, Metadata, Schema

from codriver.logger.records import RecordStream

SCALAR_SCHEMA_NAME = "codriver.Scalar"
HISTOGRAM_SCHEMA_NAME = "codriver.Histogram"


class Series(NamedTuple):
    """One scalar topic: ``steps`` [N] int64 (frames) and ``values`` [N] float64 (NaN for null)."""

    steps: np.ndarray
    values: np.ndarray


def _channels_and_messages(records: Iterable[McapRecord]) -> Iterator[tuple[Channel, Schema | None, Message]]:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels[record.channel_id]
            yield channel, schemas.get(channel.schema_id), record


def read_scalars(path: str | os.PathLike, topics: Iterable[str] | None = None) -> dict[str, Series]:
    """Every scalar topic of a codriver MCAP file as ``{topic: Series(steps, values)}``.

    Topics are the names written by ``MCAPLogger.log_scalar`` ("/train/loss_actor"); ``topics``
    restricts the result (a topic asked for but absent is simply missing from the dict). Values
    written as null (NaN or inf at logging time) come back as NaN. Messages keep file order.
    """
    wanted = None if topics is None else set(topics)
    steps: dict[str, list[int]] = {}
    values: dict[str, list[float]] = {}
    for channel, schema, message in _channels_and_messages(RecordStream(path)):
        if schema is None or schema.name != SCALAR_SCHEMA_NAME:
            continue
        if wanted is not None and channel.topic not in wanted:
            continue
        payload = json.loads(message.data)
        value = payload["value"]
        steps.setdefault(channel.topic, []).append(int(payload["step"]))
        values.setdefault(channel.topic, []).append(np.nan if value is None else float(value))
    return {
        topic: Series(np.asarray(steps[topic], dtype=np.int64), np.asarray(values[topic], dtype=np.float64))
        for topic in steps
    }


def scalar_wall_times_s(path: str | os.PathLike, topic: str) -> np.ndarray:
    """[N] wall-clock time of each message on the scalar ``topic`` (file order, as ``read_scalars``),
    in s since the file's first message: the log time ``MCAPLogger`` stamps. A resumed run's file
    keeps its earlier messages' times, so its downtime is in the curve."""
    start, times = None, []
    for channel, schema, message in _channels_and_messages(RecordStream(path)):
        start = message.log_time if start is None else start
        if channel.topic == topic and schema is not None and schema.name == SCALAR_SCHEMA_NAME:
            times.append(message.log_time - start)
    return np.asarray(times, dtype=np.float64) * 1e-9


def read_messages(path: str | os.PathLike, topic: str) -> list[tuple[int, dict]]:
    """``[(log_time_ns, decoded JSON payload)]`` of every message on ``topic``, in file order."""
    return [
        (message.log_time, json.loads(message.data))
        for channel, _, message in _channels_and_messages(RecordStream(path))
        if channel.topic == topic
    ]


def read_metadata(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """``{name: {key: value}}`` of the file's metadata records; a later record of a name wins."""
    return {r.name: dict(r.metadata) for r in RecordStream(path) if isinstance(r, Metadata)}


def read_attachments(path: str | os.PathLike) -> dict[str, bytes]:
    """``{name: data}`` of the file's attachments (e.g. "config.yaml"); a later one of a name wins."""
    return {r.name: r.data for r in RecordStream(path) if isinstance(r, Attachment)}


def schema_names(path: str | os.PathLike) -> dict[str, tuple[str, str, str]]:
    """``{topic: (schema name, schema encoding, message encoding)}`` of every channel of the file."""
    schemas: dict[int, Schema] = {}
    out: dict[str, tuple[str, str, str]] = {}
    for record in RecordStream(path):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = schemas.get(record.schema_id)
            out[record.topic] = (
                ("", "", record.message_encoding)
                if schema is None
                else (schema.name, schema.encoding, record.message_encoding)
            )
    return out
