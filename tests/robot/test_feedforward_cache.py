"""The feedforward table's cache (robot/feedforward.py): a table from the cache is the one a
fresh computation gives, bit for bit; every input the table depends on changes the key and
the table; the tables handed out cannot be written; the cache stays bounded."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mckibben_biped.gaits as gaits
from mckibben_biped.robot import feedforward as FF
from mckibben_biped.robot.model import default_model_path

N = 48   # table rows: fewer than a run's 400, the same computation per row
ARRAYS = ("phase", "q", "qd_per_rate", "tau_ff", "ankle_x_m")


@pytest.fixture(autouse=True)
def _empty_cache():
    FF.clear_cache()
    yield
    FF.clear_cache()


@pytest.fixture(scope="module")
def base():
    return {"mjcf_path": str(default_model_path()), "cycle": gaits.load_gait("walk"), "n": N,
            "speed_scale": 1.0, "hip_height_m": 0.86, "torso_rest_z_m": 0.9}


def _bits_equal(a: dict, b: dict) -> bool:
    return a["period_s"] == b["period_s"] and all(
        a[k].dtype == b[k].dtype and a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes() for k in ARRAYS)


def _counting(monkeypatch):
    calls = []
    real = FF.compute

    def counted(*args):
        calls.append(args)
        return real(*args)
    monkeypatch.setattr(FF, "compute", counted)
    return calls


def test_a_cached_table_is_a_fresh_computation_bit_for_bit(base, monkeypatch):
    calls = _counting(monkeypatch)
    first = FF.table(**base)
    again = FF.table(**base)
    assert len(calls) == 1   # the second call was served from the cache
    fresh = FF.compute(*base.values())
    assert _bits_equal(first, fresh) and _bits_equal(again, fresh)
    assert np.abs(fresh["tau_ff"]).max() > 1.0   # a real table: the legs carry the robot's weight


def _cycle(c: gaits.GaitCycle, **kw) -> gaits.GaitCycle:
    """c with fields replaced (meta keys through meta=...), a new, valid cycle."""
    return dataclasses.replace(c, **kw)


def _variants(base, tmp_path):
    """(what was changed, the table's arguments) for each input the table is computed from."""
    c = base["cycle"]
    q = c.q_rad.copy()
    q[:, 1] += 0.02   # both knees a little more bent all through the cycle
    phase = c.phase.copy()
    phase[1:-1] += 0.3 * np.diff(c.phase)[1:].min() * np.sin(np.arange(1, len(phase) - 1))
    stance = c.right_stance.copy()
    edge = int(np.argmax(~stance))   # the right foot's lift-off: a sample later
    stance[edge] = True
    xml = tmp_path / "heavier.xml"
    xml.write_text(open(base["mjcf_path"]).read().replace('mass="20.0"', 'mass="21.0"', 1))
    out = [
        ("mjcf", {"mjcf_path": str(xml)}),
        ("q_rad", {"cycle": _cycle(c, q_rad=q)}),
        ("phase", {"cycle": _cycle(c, phase=phase)}),
        ("right_stance", {"cycle": _cycle(c, right_stance=stance)}),
        ("period_s", {"cycle": _cycle(c, period_s=c.period_s * 1.05)}),
        ("speed_m_s", {"cycle": _cycle(c, speed_m_s=c.speed_m_s * 1.1)}),
        ("hip_speed_ripple", {"cycle": _cycle(c, meta={**c.meta, "hip_speed_ripple": c.meta["hip_speed_ripple"] * 1.5})}),
        ("hip_speed_peak_phase", {"cycle": _cycle(c, meta={**c.meta, "hip_speed_peak_phase":
                                                        c.meta["hip_speed_peak_phase"] + 0.1})}),
        ("n", {"n": N + 4}),
        ("speed_scale", {"speed_scale": 1.2}),
    ]
    return [(name, {**base, **kw}) for name, kw in out]


def test_every_input_that_changes_the_table_changes_the_key(base, tmp_path):
    ref = FF.table(**base)
    key = FF.table_key(*base.values())
    seen = {key}
    for name, args in _variants(base, tmp_path):
        k = FF.table_key(*args.values())
        assert k not in seen, name
        seen.add(k)
        got = FF.table(**args)
        assert not _bits_equal(got, ref), f"{name}: the table did not change"
        assert _bits_equal(got, FF.compute(*args.values())), f"{name}: the cache gave another input's table"
    assert _bits_equal(FF.table(**base), ref)   # the first table is still the first input's


def test_the_heights_and_float_bits_are_in_the_key(base):
    """The two heights set the base's height in the computation (whether or not that moves a
    torque), and a float enters by its bits: -0.0 is not 0.0, and a NaN finds itself."""
    key = FF.table_key(*base.values())
    for field, value in (("hip_height_m", 0.87), ("torso_rest_z_m", 0.91)):
        assert FF.table_key(*{**base, field: value}.values()) != key, field
    zero = {**base, "hip_height_m": 0.0}
    assert FF.table_key(*zero.values()) != FF.table_key(*{**zero, "hip_height_m": -0.0}.values())
    nan = {**base, "hip_height_m": float("nan")}
    assert FF.table_key(*nan.values()) != key


def test_a_nan_input_finds_its_own_entry(base, monkeypatch):
    """A NaN never equals itself, but its bits do: the second call with the same NaN input
    takes the first's table instead of computing it again."""
    calls = _counting(monkeypatch)
    nan = {**base, "torso_rest_z_m": float("nan")}
    FF.table(**nan)
    FF.table(**nan)
    assert len(calls) == 1


def test_what_the_table_does_not_read_shares_its_entry(base, monkeypatch):
    calls = _counting(monkeypatch)
    FF.table(**base)
    renamed = _cycle(base["cycle"], name="another", source="elsewhere", meta={**base["cycle"].meta, "note": 1})
    FF.table(**{**base, "cycle": renamed})
    assert len(calls) == 1


def test_a_table_handed_out_cannot_be_written(base):
    tab = FF.table(**base)
    want = tab["tau_ff"].copy()
    for k in ARRAYS:
        with pytest.raises(ValueError):
            tab[k][0] = 1.0
    assert np.array_equal(FF.table(**base)["tau_ff"], want)


def test_the_cache_is_bounded_and_lets_the_least_recent_go(base, monkeypatch):
    monkeypatch.setattr(FF, "CACHE_MAX", 2)
    calls = _counting(monkeypatch)
    args = [{**base, "n": N + i} for i in range(3)]
    FF.table(**args[0])
    FF.table(**args[1])
    FF.table(**args[0])          # used again: now the most recent
    FF.table(**args[2])          # a third: the least recent (args[1]) goes
    assert len(FF._cache) == 2 and len(calls) == 3
    FF.table(**args[0])
    assert len(calls) == 3       # kept
    FF.table(**args[1])
    assert len(calls) == 4       # let go, computed again
