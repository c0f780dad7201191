"""The bench's sampling (tools/bench/speed.py), on fake steppers whose cost is known: no timing."""
import numpy as np
import pytest

from mckibben_biped.tools.bench import speed


def _fake(cost_per_step, calls, name):
    def stepper(n):
        calls.append((name, n))
        return cost_per_step * n
    return stepper


def _one_reference(native_step, scheme_step, *args, **kw):
    """interleaved_ratios with the one reference "native": its ratio samples, its per-step
    seconds and the scheme's."""
    r, tn, ts = speed.interleaved_ratios({"native": native_step}, scheme_step, *args, **kw)
    return r["native"], tn["native"], ts


def test_interleaved_ratio_alternates_whole_segments_and_sums_each_side():
    calls = []
    nat, sch = _fake(1.0, calls, "native"), _fake(1.25, calls, "scheme")
    seg = 100
    r, tn, ts = _one_reference(nat, sch, 2300, reps=3, seg=seg, sub=10)
    # 23 segments in 10 sub-blocks: 3 of 3 segments and 7 of 2, native and scheme alternating
    first = calls[:20]
    assert [c[0] for c in first] == ["native", "scheme"] * 10
    assert sorted({c[1] for c in first}) == [200, 300] and sum(c[1] for c in first[::2]) == 2300
    assert all(n % seg == 0 for _, n in calls) and len(calls) == 60
    # each sample is the ratio of the two sides' sums: exactly the cost ratio here
    assert r == pytest.approx([1.0 / 1.25] * 3)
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
    (sub,), _, _ = _one_reference(drifting(1.0), drifting(1.0), 10000, reps=1, seg=100, sub=10)
    clock["t"] = 0.0
    (one,), _, _ = _one_reference(drifting(1.0), drifting(1.0), 10000, reps=1, seg=100, sub=1)
    assert abs(sub - 1.0) < 0.2 * abs(one - 1.0)


def test_steps_for_rounds_up_to_whole_segments():
    assert speed.steps_for(lambda n: 1e-5 * n, 1.0, 10000) == 100000
    assert speed.steps_for(lambda n: 1.1e-5 * n, 1.0, 10000) == 100000   # 90,910 -> 10 segments
    assert speed.steps_for(lambda n: 1e-3 * n, 0.25, 10000) == 10000      # never under one segment


def test_walk_schedule_deals_walks_to_samples_in_turn_and_alternates_the_pair_order():
    order = speed.walk_schedule(3, 4)
    assert len(order) == 24
    # each pass: one pair per sample in turn; plain first on even passes, recorded first on odd
    assert order[:6] == [(0, "plain"), (0, "recorded"), (1, "plain"), (1, "recorded"), (2, "plain"), (2, "recorded")]
    assert order[6:12] == [(0, "recorded"), (0, "plain"), (1, "recorded"), (1, "plain"), (2, "recorded"), (2, "plain")]
    for s in range(3):
        assert sum(1 for k, kind in order if k == s and kind == "plain") == 4
        assert sum(1 for k, kind in order if k == s and kind == "recorded") == 4
    assert speed.walk_schedule(2, 3, recorded=False) == [(0, "plain"), (1, "plain")] * 3


def _linear_drift_walks(samples, per, cost_plain, cost_rec, drift):
    """The walks of walk_schedule timed on a machine that slows down linearly walk by walk."""
    walks = {k: [] for k in ("sample", "loop_wall_s", "loop_cpu_s", "plain_s", "call_cpu_s",
                             "recorded_sample", "recorded_s")}
    for t, (s, kind) in enumerate(speed.walk_schedule(samples, per)):
        slow = 1.0 + drift * t
        if kind == "plain":
            walks["sample"].append(s)
            walks["plain_s"].append(cost_plain * slow)
            walks["call_cpu_s"].append(cost_plain * slow)
            walks["loop_wall_s"].append(0.9 * cost_plain * slow)
            walks["loop_cpu_s"].append(0.9 * cost_plain * slow)
        else:
            walks["recorded_sample"].append(s)
            walks["recorded_s"].append(cost_rec * slow)
    return walks


def test_a_linear_drift_cancels_in_the_rerun_ratio_over_whole_pairs_of_passes():
    walks = _linear_drift_walks(5, 4, 0.1, 0.11, 0.01)   # each walk 1 % slower than the one before
    out = speed.walk_figures(walks, 5, 10.0)
    assert out["samples"]["rerun_overhead_ratio"] == pytest.approx([1.1] * 5, rel=1e-12)
    odd = speed.walk_figures(_linear_drift_walks(5, 3, 0.1, 0.11, 0.01), 5, 10.0)   # a pass left over
    assert all(r > 1.1 for r in odd["samples"]["rerun_overhead_ratio"])


def test_dealt_walks_spread_a_short_disturbance_over_the_samples():
    """Six consecutive walks 30 % slower (another job for half a second): dealt in turn they
    slow several samples a little; taken in consecutive runs they would slow one sample by
    the whole disturbance."""
    walks = _linear_drift_walks(11, 10, 0.1, 0.11, 0.0)
    plain = [i for i, _ in enumerate(walks["plain_s"])]
    for i in plain[40:46]:
        walks["plain_s"][i] *= 1.3
    out = speed.walk_figures(walks, 11, 10.0)
    rtf = np.array(out["samples"]["realtime_factor_walk_call"])
    assert rtf.max() == pytest.approx(100.0) and rtf.min() == pytest.approx(10 * 10.0 / (0.1 * 10.3))
    consecutive = np.array(walks["plain_s"]).reshape(11, 10).sum(axis=1)   # walks 40-45 all in the fifth
    assert (10 * 10.0 / consecutive).min() < rtf.min() - 5.0


def test_a_figure_stores_its_samples_and_reports_their_median_and_iqr():
    out = {}
    samples = [1.0, 4.0, 2.0, 10.0, 3.0]
    speed._put(out, "x", samples)
    assert out["samples"]["x"] == samples
    q25, q50, q75 = np.percentile(out["samples"]["x"], [25, 50, 75])
    assert (out["x"], out["x_iqr"], out["x_iqr_rel"]) == (q50, q75 - q25, (q75 - q25) / q50) == (3.0, 2.0, 2.0 / 3.0)


class _Res:
    def __init__(self, wall, cpu):
        self.wall_s, self.meta = wall, {"cpu_s": cpu}


def test_walk_figures_are_those_of_the_stored_samples_and_walks(monkeypatch):
    """walk_speed on fake walks whose loop seconds are known: each sample sums the walks dealt
    to it, the samples and every walk's seconds are stored, and the figures are the stored
    samples' median and IQR, the run loop's and the whole call's. The recorded walks are
    stubbed out (no rerun)."""
    from mckibben_biped.tools import walking
    from mckibben_biped.tools.recording import rrd

    walls = iter([0.5, 0.5] + [0.1, 0.2, 0.1, 0.3, 0.2, 0.2, 0.1, 0.4] * 2)   # two warm-ups, then timed
    made = []

    def fake_walk(cfg, **kw):
        w = next(walls)
        made.append(w)
        return _Res(w, w / 2)
    monkeypatch.setattr(walking, "walk", fake_walk)

    def fake_recorded(cfg, path, **kw):
        path.write_bytes(b"")   # the bench removes each recording after timing it
        return _Res(0.0, 0.0)
    monkeypatch.setattr(rrd, "walk_recorded", fake_recorded)
    ticks = iter(range(1, 1000))
    monkeypatch.setattr(speed, "_clock", lambda: 0.25 * next(ticks))   # each call: 0.25 s of thread CPU
    out = speed.walk_speed(10.0, reps=8, block_s=0.0)   # one walk per sample
    walks = out["samples"]["walks"]
    assert out["walks_per_sample"] == 1 and walks["loop_wall_s"] == made[2:10]
    assert walks["sample"] == list(range(8)) and walks["recorded_sample"] == list(range(8))
    assert walks["loop_cpu_s"] == [w / 2 for w in made[2:10]]
    assert len(walks["recorded_s"]) == len(walks["minor_faults"]) == len(walks["kernel_s"]) == 8
    assert out["samples"]["realtime_factor_walk"] == pytest.approx([10.0 / w for w in made[2:10]])
    assert out["samples"]["realtime_factor_walk_cpu"] == pytest.approx([20.0 / w for w in made[2:10]])
    # the whole call: what the bench's own clocks saw around each walk() call
    assert out["samples"]["realtime_factor_walk_call"] == pytest.approx([10.0 / w for w in walks["plain_s"]])
    assert out["samples"]["realtime_factor_walk_call_cpu"] == pytest.approx([10.0 / w for w in walks["call_cpu_s"]])
    assert walks["call_cpu_s"] == [0.25] * 8 and all(p > 0.0 for p in walks["plain_s"])
    for name in ("realtime_factor_walk", "realtime_factor_walk_cpu", "realtime_factor_walk_call",
                 "realtime_factor_walk_call_cpu", "rerun_overhead_ratio"):
        q25, q50, q75 = np.percentile(out["samples"][name], [25, 50, 75])
        assert out[name] == q50 and out[f"{name}_iqr"] == q75 - q25 and out[f"{name}_iqr_rel"] == (q75 - q25) / q50
    assert out["realtime_factor_walk"] == pytest.approx(50.0)   # median of 100, 50, 100, 33, 50, 50, 100, 25


def test_walk_figures_sum_each_samples_walks():
    walks = {"sample": [0, 1, 0, 1], "loop_wall_s": [0.1, 0.2, 0.3, 0.2], "loop_cpu_s": [0.1, 0.1, 0.1, 0.1],
             "plain_s": [0.2, 0.25, 0.4, 0.25], "call_cpu_s": [0.2, 0.2, 0.2, 0.2],
             "recorded_sample": [0, 1, 0, 1], "recorded_s": [0.3, 0.3, 0.3, 0.3]}
    out = speed.walk_figures(walks, 2, 10.0)
    assert out["samples"]["realtime_factor_walk"] == pytest.approx([20.0 / 0.4, 20.0 / 0.4])
    assert out["samples"]["realtime_factor_walk_call"] == pytest.approx([20.0 / 0.6, 20.0 / 0.5])
    assert out["samples"]["rerun_overhead_ratio"] == pytest.approx([0.6 / 0.6, 0.6 / 0.5])
    assert out["samples"]["walk_outside_loop_ms"] == pytest.approx([100.0, 50.0, 100.0, 50.0])


def test_two_references_interleave_around_the_scheme_and_swap_sides():
    calls = []
    walk, sch, stand = _fake(1.0, calls, "walk"), _fake(1.25, calls, "scheme"), _fake(1.5, calls, "standing")
    r, tr, ts = speed.interleaved_ratios({"walk": walk, "standing": stand}, sch, 2000, reps=2, seg=100, sub=4)
    # 20 segments in 4 sub-blocks of 5: the scheme always between the references, which swap sides
    assert [c[0] for c in calls[:12]] == ["walk", "scheme", "standing", "standing", "scheme", "walk"] * 2
    assert all(n == 500 for _, n in calls) and len(calls) == 24
    assert r["walk"] == pytest.approx([1.0 / 1.25] * 2) and r["standing"] == pytest.approx([1.5 / 1.25] * 2)
    assert tr["walk"] == pytest.approx([1.0] * 2) and tr["standing"] == pytest.approx([1.5] * 2)
    assert ts == pytest.approx([1.25] * 2)


def test_a_linear_drift_cancels_for_both_references_over_pairs_of_sub_blocks():
    """On a machine slowing down linearly, equal-cost sides come out at a ratio of 1 for both
    references when the sub-blocks come in pairs (A S B, B S A); in a fixed order (A S B
    throughout) the drift would push them apart."""
    clock = {"t": 0.0}

    def drifting(cost):
        def stepper(n):
            t0 = clock["t"]
            clock["t"] += n
            return cost * n * (1.0 + 1e-5 * (t0 + clock["t"]) / 2.0)   # the drift at the block's middle
        return stepper
    r, _, _ = speed.interleaved_ratios({"a": drifting(1.0), "b": drifting(1.0)}, drifting(1.0), 10000,
                                       reps=1, seg=100, sub=10)
    assert r["a"] == pytest.approx([1.0], abs=1e-12) and r["b"] == pytest.approx([1.0], abs=1e-12)
    clock["t"] = 0.0
    one, _, _ = speed.interleaved_ratios({"a": drifting(1.0), "b": drifting(1.0)}, drifting(1.0), 10000,
                                         reps=1, seg=100, sub=1)
    assert one["a"][0] < 0.99 and one["b"][0] > 1.01
