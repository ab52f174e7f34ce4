"""Counter-based random numbers for env slots: a value is a hash of (stream, episode, draw).

Every env slot owns a stream (``seed + slot``); the k-th random number of episode e in that slot is
``slot_uniform(stream, e, k)``. No generator state is carried, so a batch of B slots draws exactly
what B batch-1 envs seeded ``seed, seed + 1, ...`` draw, whatever the order or subset of resets,
and the functions compile (integer ops only, no data-dependent shapes).
"""

from __future__ import annotations

import torch

_MASK32 = 0xFFFFFFFF
_GOLDEN32 = 0x9E3779B1


def _mix32(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit avalanche hash (lowbias32 structure) on int64 tensors holding values < 2**32.

    Both multipliers are < 2**31, so no int64 product overflows.
    """
    x = x & _MASK32
    x = x ^ (x >> 16)
    x = (x * 0x7FEB352D) & _MASK32
    x = x ^ (x >> 15)
    x = (x * 0x2C1B3C6D) & _MASK32
    return x ^ (x >> 16)


def slot_streams(seed: int, n_slots: int, device=None) -> torch.Tensor:
    """[n_slots] int64 stream ids ``seed + slot`` (mod 2**32): slot i of a batch seeded ``seed``
    draws what slot 0 of a batch-1 env seeded ``seed + i`` draws."""
    return (torch.arange(n_slots, dtype=torch.int64, device=device) + int(seed)) & _MASK32


def slot_uniform(stream: torch.Tensor, episode: torch.Tensor, draw: int) -> torch.Tensor:
    """[B] float32 uniform in [0, 1): the ``draw``-th number of episode ``episode`` of ``stream``.

    stream, episode: [B] int64. draw: a Python int naming which quantity is drawn (road, start
    position, ...), so adding a draw never shifts the others.
    """
    h = _mix32(_mix32(stream) ^ (episode & _MASK32))
    h = _mix32(h ^ ((draw * _GOLDEN32 + 0x632BE5AB) & _MASK32))
    return (h >> 8).to(torch.float32) * (1.0 / 16777216.0)
