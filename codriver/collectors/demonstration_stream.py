"""Demonstrations written as they happen: an append-only set of rows on disk that a crash cannot
lose (every row is flushed to the operating system when it is appended).

A stream is a directory::

    <path>/stream.json     who drove, where, when, and every field's dtype and per-row shape
    <path>/<field>.bin     the rows of one field, raw little-endian, appended one per step

``load_demonstration_stream`` reads the rows that every field holds in full (a row cut short by a
crash is left out) as a [N] TensorDict; ``load_demonstrations`` (demonstrations.py) reads a stream
directory the same way, so a person's session feeds the imitation loops like any demonstration set.
A field name with dots is a nested key (``"human.intervene"`` -> ``("human", "intervene")``).
"""

from __future__ import annotations

import datetime
import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

import codriver

HEADER_FILE = "stream.json"
STREAM_FORMAT_VERSION = 1
REQUIRED_METADATA = ("driver", "scenario")


def _numpy_dtype(dtype: torch.dtype) -> np.dtype:
    return np.dtype(torch.empty((), dtype=dtype).numpy().dtype).newbyteorder("<")


class DemonstrationStream:
    """Appends rows of ``fields`` (name -> (torch dtype, per-row shape)) under ``path``; each
    ``append`` hands its bytes to the operating system before it returns.

    ``metadata`` must name ``driver`` and ``scenario``; ``fsync`` also forces every row to the disk
    (survives a power cut, not only a crash of the process).
    """

    def __init__(
        self,
        path: str | Path,
        fields: Mapping[str, tuple[torch.dtype, tuple[int, ...]]],
        metadata: Mapping,
        *,
        fsync: bool = False,
    ) -> None:
        self.path = Path(path)
        missing = [name for name in REQUIRED_METADATA if name not in metadata]
        if missing:
            raise ValueError(f"DemonstrationStream({self.path}): metadata lacks {missing} (needs {REQUIRED_METADATA})")
        if (self.path / HEADER_FILE).exists():
            raise FileExistsError(f"DemonstrationStream: {self.path} already holds a stream; choose a new directory")
        self.fields = {name: (dtype, tuple(shape)) for name, (dtype, shape) in fields.items()}
        header = {
            **metadata,
            "recorded_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "codriver_version": codriver.__version__,
            "fields": {name: {"dtype": str(dtype), "shape": list(shape)} for name, (dtype, shape) in fields.items()},
            "stream_format_version": STREAM_FORMAT_VERSION,
        }
        text = json.dumps(header, indent=2, sort_keys=True)  # fails before anything is written
        self.path.mkdir(parents=True, exist_ok=True)
        (self.path / HEADER_FILE).write_text(text + "\n")
        self.fsync = fsync
        self.rows = 0

    def append(self, row: Mapping[str, torch.Tensor]) -> None:
        """Write one row (a value per field, of the field's shape) and flush it."""
        if set(row) != set(self.fields):
            raise KeyError(f"DemonstrationStream.append: row has {sorted(row)}, the stream {sorted(self.fields)}")
        payload = {}
        for name, (dtype, shape) in self.fields.items():
            value = torch.as_tensor(row[name]).detach().to("cpu", dtype)
            if tuple(value.shape) != shape:
                raise ValueError(f"DemonstrationStream.append: {name} has shape {list(value.shape)}, not {list(shape)}")
            payload[name] = value.numpy().astype(_numpy_dtype(dtype), copy=False).tobytes()
        for name, data in payload.items():  # opened per row: nothing is left buffered or open between steps
            with open(self.path / f"{name}.bin", "ab") as file:
                file.write(data)
                if self.fsync:
                    file.flush()
                    os.fsync(file.fileno())
        self.rows += 1


def is_demonstration_stream(path: str | Path) -> bool:
    return (Path(path) / HEADER_FILE).is_file()


def load_demonstration_stream(path: str | Path) -> tuple[TensorDict, dict]:
    """The complete rows of the stream at ``path`` as a [N] TensorDict, and its header."""
    path = Path(path)
    header_file = path / HEADER_FILE
    if not header_file.is_file():
        raise FileNotFoundError(f"load_demonstration_stream: {header_file} does not exist")
    try:
        header = json.loads(header_file.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"load_demonstration_stream: {header_file}, line {error.lineno}: {error.msg}") from error
    if header.get("stream_format_version") != STREAM_FORMAT_VERSION:
        raise ValueError(
            f"load_demonstration_stream: {header_file} has stream_format_version "
            f"{header.get('stream_format_version')!r}, this codriver reads {STREAM_FORMAT_VERSION}"
        )
    fields = {
        name: (getattr(torch, spec["dtype"].removeprefix("torch.")), tuple(spec["shape"]))
        for name, spec in header["fields"].items()
    }
    row_items = {name: int(np.prod(shape, dtype=np.int64)) for name, (_, shape) in fields.items()}
    row_bytes = {name: row_items[name] * _numpy_dtype(dtype).itemsize for name, (dtype, _) in fields.items()}
    files = {name: path / f"{name}.bin" for name in fields}
    rows = min((files[name].stat().st_size // row_bytes[name] if files[name].exists() else 0) for name in fields)
    data = {}
    for name, (dtype, shape) in fields.items():
        values = np.fromfile(files[name], dtype=_numpy_dtype(dtype), count=rows * row_items[name])
        data[tuple(name.split(".")) if "." in name else name] = torch.from_numpy(values.copy()).reshape(rows, *shape)
    demos = TensorDict({}, batch_size=[rows])
    for key, value in data.items():
        demos.set(key, value)
    return demos, {**header, "num_frames": rows}
