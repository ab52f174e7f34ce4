"""Demonstrations on disk: rollouts as memory-mapped TensorDicts with metadata beside them.

A demonstration set is a directory::

    <path>/data/           TensorDict.memmap of the [B, T] rollout (TorchRL layout, with "next")
    <path>/metadata.json   who drove, where, when, with which codriver and git revision

The take-over thesis (§4.6.1, §5.1) records per participant the ray-cast observations and the
steering / accelerator / brake actions after each take-over request, with the road design, the TOR
position and the outcome; the env's ``("next", "info", ...)`` facts carry the latter, the metadata
the rest.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import shutil
import subprocess
from collections.abc import Mapping
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

import codriver
from codriver.collectors.demonstration_stream import is_demonstration_stream, load_demonstration_stream
from codriver.keys import INFO

DATA_DIR = "data"
METADATA_FILE = "metadata.json"
FORMAT_VERSION = 1
REQUIRED_METADATA = ("driver", "scenario")
"""Who drove (participant id or expert name) and where (the env scenario)."""


def git_revision() -> str | None:
    """The git revision of the codriver checkout, or None outside a git checkout."""
    source_dir = Path(codriver.__file__).resolve().parent
    try:
        result = subprocess.run(["git", "rev-parse", "HEAD"], cwd=source_dir, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return result.stdout.strip() if result.returncode == 0 else None


def save_demonstrations(demos: TensorDictBase, path: str | Path, metadata: Mapping, *, overwrite: bool = False) -> Path:
    """Write ``demos`` (a [B, T] or [N] rollout) memory-mapped under ``path``, with ``metadata``.

    ``metadata`` must name ``driver`` and ``scenario``; anything else JSON-serialisable may join
    them (e.g. ``track``: the track file, ``participant``: demographics). Added automatically:
    ``recorded_utc`` (unless given), ``codriver_version``, ``git_revision``, ``batch_size``,
    ``num_frames``, ``keys`` (dtype and shape of every stored entry), ``road_ids`` (the roads
    driven, when the rollout carries ``("info", "road_id")``) and ``format_version``.
    """
    path = Path(path)
    missing = [name for name in REQUIRED_METADATA if name not in metadata]
    if missing:
        raise ValueError(f"save_demonstrations({path}): metadata lacks {missing} (required: {REQUIRED_METADATA})")
    if path.exists() and any(path.iterdir()):
        if not overwrite:
            raise FileExistsError(f"save_demonstrations: {path} exists and is not empty (pass overwrite=True)")
        shutil.rmtree(path)
    record = {
        **metadata,
        "recorded_utc": metadata.get(
            "recorded_utc", datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        ),
        "codriver_version": codriver.__version__,
        "git_revision": git_revision(),
        "batch_size": list(demos.batch_size),
        "num_frames": demos.numel(),
        "keys": {
            _key_name(key): {"dtype": str(value.dtype), "shape": list(value.shape)}
            for key, value in demos.items(include_nested=True, leaves_only=True)
        },
        "format_version": FORMAT_VERSION,
    }
    road_id = demos.get((INFO, "road_id"), None)
    if road_id is not None:
        record["road_ids"] = torch.unique(road_id).tolist()
    text = json.dumps(record, indent=2, sort_keys=True)  # fails before anything is written
    path.mkdir(parents=True, exist_ok=True)
    demos.memmap(path / DATA_DIR)
    (path / METADATA_FILE).write_text(text + "\n")
    return path


def load_demonstrations(path: str | Path) -> tuple[TensorDict, dict]:
    """Load a demonstration set written by ``save_demonstrations``: (memory-mapped TensorDict,
    metadata). A demonstration stream (``demonstration_stream``: a person's session written as it
    happened) loads as its complete rows, [N]. A missing or damaged set raises an error that names
    the path."""
    path = Path(path)
    if is_demonstration_stream(path):
        return load_demonstration_stream(path)
    if not path.is_dir():
        raise FileNotFoundError(f"load_demonstrations: no demonstration set at {path}")
    metadata_file, data_dir = path / METADATA_FILE, path / DATA_DIR
    for needed in (metadata_file, data_dir):
        if not needed.exists():
            raise FileNotFoundError(f"load_demonstrations: {path} is not a demonstration set ({needed} is missing)")
    try:
        metadata = json.loads(metadata_file.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(
            f"load_demonstrations: {metadata_file}, line {error.lineno}: not valid JSON ({error.msg})"
        ) from error
    if metadata.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"load_demonstrations: {metadata_file} has format_version {metadata.get('format_version')!r}, "
            f"this codriver reads {FORMAT_VERSION}"
        )
    try:
        demos = TensorDict.load_memmap(data_dir)
    except Exception as error:
        raise ValueError(f"load_demonstrations: cannot read the tensors under {data_dir}: {error}") from error
    if list(demos.batch_size) != metadata["batch_size"]:
        raise ValueError(
            f"load_demonstrations: {data_dir} holds batch size {list(demos.batch_size)}, "
            f"{metadata_file} says {metadata['batch_size']}"
        )
    return demos, metadata


def record_demonstrations(
    env: EnvBase,
    expert_policy,
    n_frames: int,
    path: str | Path,
    metadata: Mapping,
    *,
    exploration_type: ExplorationType = ExplorationType.DETERMINISTIC,
    overwrite: bool = False,
) -> tuple[TensorDict, dict]:
    """Roll ``expert_policy`` out in ``env`` for at least ``n_frames`` frames and save them.

    The rollout runs ceil(n_frames / B) steps of the batched env, resetting finished slots as it
    goes, and is stored as [B, T]. ``expert_policy`` is any TensorDict policy: an expert, a
    ``HumanGuidance`` around an agent (a guided session, which stores J), or
    ``HumanGuidance(NeutralPolicy(spec), human)`` for a human driving alone (give the env an
    ``InitTracker`` or an ``"episode"`` counter so the human sees episode starts). For a
    codriver ``DrivingEnv`` the metadata gains ``scenario`` and ``env_config`` (the scenario's
    config fields) unless given. Returns what ``load_demonstrations(path)`` returns.
    """
    if n_frames < 1:
        raise ValueError(f"record_demonstrations: n_frames must be >= 1, got {n_frames}")
    batch = env.batch_size.numel()
    steps = math.ceil(n_frames / batch)
    with set_exploration_type(exploration_type), torch.no_grad():
        demos = env.rollout(steps, expert_policy, break_when_any_done=False)
    if demos.batch_dims == 1:  # an unbatched env gives [T]
        demos = demos.unsqueeze(0)
    scenario = getattr(getattr(env, "base_env", env), "scenario", None)
    if scenario is not None:
        metadata = {"scenario": scenario.name, "env_config": dataclasses.asdict(scenario.cfg), **metadata}
    save_demonstrations(demos, path, metadata, overwrite=overwrite)
    return load_demonstrations(path)


def _key_name(key) -> str:
    return key if isinstance(key, str) else ".".join(key)
