from types import SimpleNamespace

import pytest

from codriver.bench import interleave


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


@pytest.fixture
def clock(monkeypatch):
    c = FakeClock()
    monkeypatch.setattr(interleave, "time", SimpleNamespace(perf_counter=c))
    return c


def worker(clock, log, name, seconds_per_call, items_per_call):
    def fn():
        log.append(name)
        clock.now += seconds_per_call
        return items_per_call

    return fn


def test_sides_alternate_order_and_rates_are_items_per_second(clock):
    log = []
    sides = {"ours": worker(clock, log, "ours", 0.1, 10), "peer": worker(clock, log, "peer", 0.25, 1)}
    slices = interleave.interleave(sides, rounds=3, slice_s=0.5)
    # ours needs 5 calls of 0.1 s to pass 0.5 s, the peer 2 calls of 0.25 s; round 1 runs the peer first
    assert log == ["ours"] * 5 + ["peer"] * 2 + ["peer"] * 2 + ["ours"] * 5 + ["ours"] * 5 + ["peer"] * 2
    assert [(s.side, s.round, s.calls) for s in slices] == [
        ("ours", 0, 5),
        ("peer", 0, 2),
        ("peer", 1, 2),
        ("ours", 1, 5),
        ("ours", 2, 5),
        ("peer", 2, 2),
    ]
    assert interleave.rates(slices, "ours") == pytest.approx([100.0] * 3)
    assert interleave.rates(slices, "peer") == pytest.approx([4.0] * 3)
    assert interleave.median_ratio(slices, "ours", "peer") == pytest.approx(25.0)


def test_median_ratio_pairs_rounds_and_ignores_one_disturbed_round(clock):
    speeds = iter([0.1, 0.1, 1.0, 0.1])  # one call per slice; round 2 is slowed 10x by a foreign load

    def ours():
        clock.now += next(speeds)
        return 10

    def peer():
        clock.now += 1.0
        return 1

    slices = interleave.interleave({"ours": ours, "peer": peer}, rounds=4, slice_s=0.05)
    # per-round ratios 100, 100, 10, 100: the median is 100, the mean would be 77.5
    assert interleave.median_ratio(slices, "ours", "peer") == pytest.approx(100.0)
    summary = interleave.side_summary(slices, "ours")
    assert summary["slice_rates"] == [100.0, 100.0, 10.0, 100.0]
    assert summary["median_rate"] == 100.0
    assert summary["items"] == 40
    assert len(summary["slice_foreign_cores"]) == 4


def test_min_calls_and_bad_arguments(clock):
    log = []
    slices = interleave.interleave({"a": worker(clock, log, "a", 1.0, 1)}, rounds=1, slice_s=0.1, min_calls=3)
    assert slices[0].calls == 3 and slices[0].rate == pytest.approx(1.0)
    with pytest.raises(ValueError, match="slice_s"):
        interleave.interleave({"a": worker(clock, log, "a", 1.0, 1)}, rounds=1, slice_s=0.0)
    with pytest.raises(ValueError, match="round"):
        interleave.interleave({"a": worker(clock, log, "a", 1.0, 1)}, rounds=0, slice_s=1.0)
    with pytest.raises(KeyError, match="'b'"):
        interleave.side_summary(slices, "b")
