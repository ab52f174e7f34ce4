"""Recover an MCAP file cut short by a kill: keep every complete record, write a finished file.

The Python ``mcap`` package has no ``recover`` (only the Go CLI's ``mcap recover`` does this).
A writer killed before ``finish()`` leaves a file without DataEnd, summary and footer, whose last
record may be torn; everything before that record is intact: the chunks closed by
``Writer.flush()`` and the metadata and attachments. ``recover_mcap`` streams those records and
re-writes them into a new, indexed file.

Command line: ``python -m codriver.logger.recover SRC [DST]`` (``codriver-eval recover`` calls
``recover_mcap``).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, McapRecord, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from codriver.logger.reader import RecordStream


@dataclass(frozen=True)
class RecoverReport:
    """What ``recover_mcap`` kept. ``source_finished``: the source already had its footer."""

    messages: int
    channels: int
    schemas: int
    metadata: int
    attachments: int
    source_finished: bool
    stopped_by: str | None


@dataclass
class CopiedRecords:
    """What ``copy_records`` wrote: counts per record kind, and the new ids of what it registered."""

    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("messages", "channels", "schemas", "metadata", "attachments"), 0))
    channel_ids: dict[str, int] = field(default_factory=dict)
    """topic -> channel id in the new file."""
    schema_ids: dict[tuple[str, str, bytes], int] = field(default_factory=dict)
    """(name, encoding, data) -> schema id in the new file."""
    messages_per_topic: dict[str, int] = field(default_factory=dict)


def copy_records(records: Iterable[McapRecord], writer: Writer,
                 keep_message: Callable[[Channel, Schema | None, Message], bool] | None = None) -> CopiedRecords:
    """Re-write the data records of ``records`` into a started ``writer``.

    Schemas and channels are registered once each (a finished file repeats them in its summary;
    channels of one topic are merged); ``keep_message(channel, schema, message)`` filters
    messages (``schema`` is None for a schemaless channel).
    """
    out = CopiedRecords()
    schemas: dict[int, Schema] = {}
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    channels: dict[int, Channel] = {}
    for record in records:
        if isinstance(record, Schema) and record.id not in schema_ids:
            schemas[record.id] = record
            key = (record.name, record.encoding, record.data)
            if key not in out.schema_ids:
                out.schema_ids[key] = writer.register_schema(record.name, record.encoding, record.data)
                out.counts["schemas"] += 1
            schema_ids[record.id] = out.schema_ids[key]
        elif isinstance(record, Channel) and record.id not in channel_ids:
            channels[record.id] = record
            if record.topic not in out.channel_ids:
                out.channel_ids[record.topic] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0),
                    dict(record.metadata))
                out.counts["channels"] += 1
            channel_ids[record.id] = out.channel_ids[record.topic]
        elif isinstance(record, Message):
            channel = channels[record.channel_id]
            if keep_message is None or keep_message(channel, schemas.get(channel.schema_id), record):
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
                out.counts["messages"] += 1
                out.messages_per_topic[channel.topic] = out.messages_per_topic.get(channel.topic, 0) + 1
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, dict(record.metadata))
            out.counts["metadata"] += 1
        elif isinstance(record, Attachment):
            writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
            out.counts["attachments"] += 1
    return out


def recover_mcap(src: str | os.PathLike, dst: str | os.PathLike) -> RecoverReport:
    """Write every complete record of ``src`` (finished or cut short) into a finished file ``dst``.

    ``dst`` appears atomically (written beside it, then renamed), so ``dst == src`` recovers in
    place. Raises FileNotFoundError if ``src`` is missing and ValueError if it is not MCAP.
    """
    src, dst = Path(src), Path(dst)
    with open(src, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise ValueError(f"{src} is not an MCAP file (bad magic bytes)")
    records = RecordStream(src)
    dst.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=dst.parent, prefix=f".{dst.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as out:
            writer = Writer(out, compression=CompressionType.ZSTD)
            writer.start(profile="", library="codriver-recover")
            copied = copy_records(records, writer)
            writer.finish()
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, dst)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return RecoverReport(**copied.counts, source_finished=records.finished, stopped_by=records.stopped_by)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="codriver-eval recover", description=__doc__.splitlines()[0])
    parser.add_argument("src", type=Path, help="the MCAP file cut short")
    parser.add_argument("dst", type=Path, nargs="?", help="output file (default: SRC with .recovered.mcap)")
    args = parser.parse_args(argv)
    dst = args.dst or args.src.with_suffix(".recovered.mcap")
    report = recover_mcap(args.src, dst)
    state = "was finished" if report.source_finished else f"was cut short ({report.stopped_by})"
    print(f"{args.src} {state}; wrote {dst}: {report.messages} messages on {report.channels} channels, "
          f"{report.metadata} metadata, {report.attachments} attachments")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
