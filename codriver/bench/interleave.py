"""Interleaved timing: two or more sides run in short alternating slices, so a load that other
processes put on a shared machine falls on every side alike; each slice records the foreign load
measured while it ran (``load.LoadMeter``), and a ratio is the median of the per-round ratios.

A side is a callable doing one unit of work (an env step, a training iteration) and returning how
many items it did (env-steps, frames). Round r runs every side once, for ``slice_s`` seconds each
(at least ``min_calls`` calls); the order reverses every other round (A B, B A, A B, ...) so a
load that drifts within a round does not always favour the side that runs first.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from codriver.bench.load import LoadMeter


@dataclass(frozen=True)
class Slice:
    """One side's run within one round: items done, calls, wall seconds, foreign cores meanwhile."""

    side: str
    round: int
    items: float
    calls: int
    seconds: float
    foreign_cores: float

    @property
    def rate(self) -> float:
        """Items per second."""
        return self.items / self.seconds


def run_slice(fn: Callable[[], float], slice_s: float, min_calls: int = 1) -> tuple[float, int, float, float]:
    """Call ``fn`` until ``slice_s`` passed and at least ``min_calls`` calls: (items, calls, seconds, foreign cores)."""
    if slice_s <= 0 or min_calls < 1:
        raise ValueError(f"slice_s must be > 0 and min_calls >= 1, got slice_s={slice_s}, min_calls={min_calls}")
    items, calls = 0.0, 0
    with LoadMeter() as load:
        t0 = time.perf_counter()
        while True:
            items += fn()
            calls += 1
            elapsed = time.perf_counter() - t0
            if calls >= min_calls and elapsed >= slice_s:
                break
    return items, calls, elapsed, load.foreign_cores


def interleave(
    sides: Mapping[str, Callable[[], float]], rounds: int, slice_s: float, min_calls: int = 1
) -> list[Slice]:
    """``rounds`` rounds of every side for ``slice_s`` seconds each, alternating order (module docstring)."""
    if len(sides) < 1 or rounds < 1:
        raise ValueError(f"need at least one side and one round, got {len(sides)} sides, {rounds} rounds")
    names = list(sides)
    slices = []
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            items, calls, seconds, foreign = run_slice(sides[name], slice_s, min_calls)
            slices.append(Slice(name, r, items, calls, seconds, foreign))
    return slices


def rates(slices: list[Slice], side: str) -> list[float]:
    """The side's items/s, round by round."""
    return [s.rate for s in sorted(slices, key=lambda s: s.round) if s.side == side]


def median_ratio(slices: list[Slice], numerator: str, denominator: str) -> float:
    """Median over rounds of rate(numerator) / rate(denominator), both from the same round."""
    return statistics.median(a / b for a, b in zip(rates(slices, numerator), rates(slices, denominator), strict=True))


def side_summary(slices: list[Slice], side: str) -> dict:
    """Median items/s of a side, every slice's items/s and foreign cores, and the totals."""
    mine = sorted((s for s in slices if s.side == side), key=lambda s: s.round)
    if not mine:
        raise KeyError(f"no slice of side {side!r} (sides: {sorted({s.side for s in slices})})")
    return {
        "median_rate": round(statistics.median(s.rate for s in mine), 1),
        "slice_rates": [round(s.rate, 1) for s in mine],
        "slice_foreign_cores": [round(s.foreign_cores, 2) for s in mine],
        "median_foreign_cores": round(statistics.median(s.foreign_cores for s in mine), 2),
        "items": sum(s.items for s in mine),
        "seconds": round(sum(s.seconds for s in mine), 2),
    }
