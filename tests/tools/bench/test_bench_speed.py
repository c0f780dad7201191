"""The bench's sampling (tools/bench/speed.py), on fake steppers whose cost is known: no timing."""
import pytest

from mckibben_biped.tools.bench import speed


def _fake(cost_per_step, calls, name):
    def stepper(n):
        calls.append((name, n))
        return cost_per_step * n
    return stepper


def test_interleaved_ratio_alternates_whole_segments_and_sums_each_side():
    calls = []
    nat, sch = _fake(1.0, calls, "native"), _fake(1.25, calls, "scheme")
    seg = 100
    sp, tn, ts = speed.interleaved_ratio(nat, sch, 2300, reps=3, seg=seg, sub=10)
    # 23 segments in 10 sub-blocks: 3 of 3 segments and 7 of 2, native and scheme alternating
    first = calls[:20]
    assert [c[0] for c in first] == ["native", "scheme"] * 10
    assert sorted({c[1] for c in first}) == [200, 300] and sum(c[1] for c in first[::2]) == 2300
    assert all(n % seg == 0 for _, n in calls) and len(calls) == 60
    # each sample is the ratio of the two sides' sums: exactly the cost ratio here
    assert sp["median"] == pytest.approx(1.0 / 1.25) and sp["iqr"] == pytest.approx(0.0, abs=1e-15)
    assert tn == pytest.approx([1.0] * 3) and ts == pytest.approx([1.25] * 3)


def test_a_drift_within_a_sample_hits_both_sides():
    """A machine that slows down step by step (a load coming on) slows the two sides of every
    sub-block alike: the ratio of sums stays near the true cost ratio, whereas one block per
    side, back to back, would charge the whole drift to the side stepped second."""
    clock = {"t": 0.0}

    def drifting(cost):
        def stepper(n):
            clock["t"] += n
            return cost * n * (1.0 + clock["t"] * 1e-5)   # 1 % slower every 1000 steps
        return stepper
    sp, _, _ = speed.interleaved_ratio(drifting(1.0), drifting(1.0), 10000, reps=1, seg=100, sub=10)
    clock["t"] = 0.0
    one, _, _ = speed.interleaved_ratio(drifting(1.0), drifting(1.0), 10000, reps=1, seg=100, sub=1)
    assert abs(sp["median"] - 1.0) < 0.2 * abs(one["median"] - 1.0)


def test_steps_for_rounds_up_to_whole_segments():
    assert speed.steps_for(lambda n: 1e-5 * n, 1.0, 10000) == 100000
    assert speed.steps_for(lambda n: 1.1e-5 * n, 1.0, 10000) == 100000   # 90,910 -> 10 segments
    assert speed.steps_for(lambda n: 1e-3 * n, 0.25, 10000) == 10000      # never under one segment


def test_paired_sums_orders_abba_so_a_linear_drift_cancels():
    order, clock = [], {"t": 0.0}

    def side(name, cost):
        def call():
            order.append(name)
            clock["t"] += 1.0
            return cost * (1.0 + 0.05 * clock["t"])   # each call 5 % slower than the one before
        return call
    a, b = speed.paired_sums(side("a", 1.0), side("b", 1.1), 4)
    assert order == ["a", "b", "b", "a", "a", "b", "b", "a"]
    assert b / a == pytest.approx(1.1, rel=1e-12)   # drift cancels exactly over whole ABBA pairs
    clock["t"], order[:] = 0.0, []
    a, b = speed.paired_sums(side("a", 1.0), side("b", 1.1), 3)   # an odd count: one pair left over
    assert order == ["a", "b", "b", "a", "a", "b"] and b / a > 1.1
