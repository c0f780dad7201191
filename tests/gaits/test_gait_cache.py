"""The generated cycles' cache (gaits/cache.py): a cycle from the cache is the one a fresh
generation gives, bit for bit; every input a generated cycle depends on changes the key and
the cycle; a cycle handed out cannot be written; the cache stays bounded."""
from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

import mckibben_biped.gaits as gaits
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.gaits import cache as GC
from mckibben_biped.gaits import generator, retarget

T = np.linspace(0.0, 3.0, 301)   # playback times across a few cycles


@pytest.fixture(autouse=True)
def _empty_cache():
    GC.clear_cache()
    yield
    GC.clear_cache()


def _fresh(name="walk", geometry=None, speed_m_s=None, step_length_m=None) -> gaits.GaitCycle:
    """The cycle built now, as load_gait builds a preset, without the cache."""
    if speed_m_s is None and step_length_m is None:
        return generator.preset(name, geometry)
    v = generator.PRESETS[name]["speed_m_s"] if speed_m_s is None else speed_m_s
    return generator.for_speed(v, step_length_m, geometry, name=name)


def _bits_equal(a: gaits.GaitCycle, b: gaits.GaitCycle) -> bool:
    same = (a.name == b.name and a.source == b.source and a.meta == b.meta
            and all(np.float64(getattr(a, f)).tobytes() == np.float64(getattr(b, f)).tobytes()
                    for f in ("period_s", "speed_m_s", "step_length_m"))
            and all(getattr(a, f).dtype == getattr(b, f).dtype and getattr(a, f).tobytes() == getattr(b, f).tobytes()
                    for f in ("phase", "q_rad", "right_stance")))
    # played back: the spline the cycle carries gives the same angles, rates and accelerations
    return same and all(x.tobytes() == y.tobytes() for x, y in zip(a.sample(T), b.sample(T)))


def _counting(monkeypatch):
    """Count the generations. The counter replaces generator.generate, which changes the key
    (its code is in it), the same for every call while it stays in place."""
    calls = []
    real = generator.generate

    def counted(*args, **kw):
        calls.append(args)
        return real(*args, **kw)
    monkeypatch.setattr(generator, "generate", counted)
    return calls


def test_a_cached_cycle_is_a_fresh_generation_bit_for_bit(monkeypatch):
    calls = _counting(monkeypatch)
    first = gaits.load_gait("walk")
    again = gaits.load_gait("walk")
    assert len(calls) == 1   # the second call was served from the cache
    fresh = _fresh()
    assert _bits_equal(first, fresh) and _bits_equal(again, fresh)
    assert first is not again and first.meta is not again.meta   # each caller its own object and meta
    t1, t2 = first.table(400), fresh.table(400)
    assert all(np.asarray(t1[k]).tobytes() == np.asarray(t2[k]).tobytes() for k in ("q", "qd", "qdd", "right_stance"))
    assert np.ptp(fresh.q_rad[:, 1]) > 0.3   # a real cycle: the knee bends and straightens


def _variants():
    """(what was changed, load_gait's arguments, a monkeypatch to apply, whether the cycle
    changes) for each input of a generated cycle. N_SAMPLES is read when generate() is
    defined (its default argument), so it changes the key but not the cycle: the key errs
    on the side of a fresh generation."""
    g = generator.LegGeometry(**gaits.load_gait("walk").meta["geometry"])   # the preset's, its hip height included
    out = [
        ("name", {"name_or_path": "walk-slow"}, None, True),
        ("speed_m_s", {"speed_m_s": 0.7}, None, True),
        ("step_length_m", {"step_length_m": 0.4}, None, True),
        ("PRESETS", {}, lambda mp: mp.setitem(generator.PRESETS, "walk", {"speed_m_s": 0.75}), True),
        ("N_SAMPLES", {}, lambda mp: mp.setattr(generator, "N_SAMPLES", 128), False),
        ("ANKLE_SOFT_LIMIT", {}, lambda mp: mp.setattr(generator, "ANKLE_SOFT_LIMIT", False), True),
        ("ANKLE_LIMIT_MARGIN_RAD", {}, lambda mp: mp.setattr(retarget, "ANKLE_LIMIT_MARGIN_RAD", 0.15), True),
        ("a function replaced", {}, lambda mp: mp.setattr(generator, "pendulum_ripple",
                                                          lambda *a, _f=generator.pendulum_ripple: 0.5 * _f(*a)), True),
        ("a method replaced", {}, lambda mp: mp.setattr(generator.LegGeometry, "max_step_m",
                                                        lambda self: 0.0), None),
        # the preset's own geometry passed explicitly: another input (for_speed then keeps its
        # hip height instead of deriving one), the same cycle
        ("the preset's geometry passed", {"geometry": g}, None, False),
    ]
    for f in dataclasses.fields(g):
        value = getattr(g, f.name)
        out.append((f"geometry.{f.name}", {"geometry": dataclasses.replace(g, **{f.name: value * 0.98})}, None, True))
    return out


def test_every_input_that_changes_the_cycle_changes_the_key(monkeypatch):
    base = gaits.load_gait("walk")
    seen = {GC.generated_key("walk", None, None, None)}
    refused = []
    for name, kw, patch, changes in _variants():
        with monkeypatch.context() as mp:
            if patch is not None:
                patch(mp)
            args = {"name_or_path": "walk", **kw}
            inputs = (args["name_or_path"], args.get("geometry"), args.get("speed_m_s"), args.get("step_length_m"))
            key = GC.generated_key(*inputs)
            assert key not in seen, name
            seen.add(key)
            try:
                fresh = _fresh(*inputs)
            except InputError:
                refused.append(name)   # the generator refuses it (the replaced method says no step fits)
                with pytest.raises(InputError):
                    gaits.load_gait(**args)
                continue
            got = gaits.load_gait(**args)
            assert _bits_equal(got, fresh), f"{name}: the cache gave another input's cycle"
            assert _bits_equal(gaits.load_gait(**args), fresh), f"{name}: the cached cycle is not the fresh one"
            assert _bits_equal(got, base) != changes, f"{name}: the cycle did not change"
    assert refused == ["a method replaced"]
    assert _bits_equal(gaits.load_gait("walk"), base)   # the first cycle is still the first input's


def test_the_mjcf_enters_the_key(tmp_path, monkeypatch):
    """The generator saturates the ankle at the shipped MJCF's range: the file's bytes are in
    the key (a copy edited elsewhere stands in for an edit of the shipped file here)."""
    k0 = GC.generated_key("walk", None, None, None)
    mjcf = tmp_path / "biped.xml"
    shutil.copy(GC._mjcf(), mjcf)
    monkeypatch.setattr(GC, "_MJCF", str(mjcf))
    assert GC.generated_key("walk", None, None, None) == k0   # the same bytes
    mjcf.write_text(mjcf.read_text().replace('name="ankle_r"', 'name="ankle_r" ', 1))
    assert GC.generated_key("walk", None, None, None) != k0


def test_the_source_files_enter_the_key_as_they_are_now(tmp_path, monkeypatch):
    """A module's source is keyed by its bytes, re-read when the file changes: the same key
    while it stays, another once it is edited."""
    src = tmp_path / "generator.py"
    shutil.copy(generator.__file__, src)
    monkeypatch.setattr(generator, "__file__", str(src))
    k0 = GC.generated_key("walk", None, None, None)
    assert GC.generated_key("walk", None, None, None) == k0
    src.write_text(src.read_text() + "\n# an edit\n")
    assert GC.generated_key("walk", None, None, None) != k0


def test_a_setting_put_back_finds_its_first_entry(monkeypatch):
    calls = _counting(monkeypatch)
    gaits.load_gait("walk")
    with monkeypatch.context() as mp:
        mp.setattr(generator, "ANKLE_SOFT_LIMIT", False)
        gaits.load_gait("walk")
    gaits.load_gait("walk")   # the setting as it was: the first cycle, not generated again
    assert len(calls) == 2


def test_a_cycle_handed_out_cannot_be_written():
    c = gaits.load_gait("walk")
    want = c.q_rad.copy()
    for arr in (c.phase, c.q_rad, c.right_stance, c._spline.c, c._spline.x):
        with pytest.raises(ValueError):
            arr[0] = 1.0
    c.meta["hip_speed_ripple"] = 99.0
    c.meta["geometry"]["thigh_m"] = 99.0
    again = gaits.load_gait("walk")
    assert again.meta["hip_speed_ripple"] != 99.0 and again.meta["geometry"]["thigh_m"] != 99.0
    assert np.array_equal(again.q_rad, want) and _bits_equal(again, _fresh())


def test_the_cache_is_bounded_and_lets_the_least_recent_go(monkeypatch):
    monkeypatch.setattr(GC, "CACHE_MAX", 2)
    calls = _counting(monkeypatch)
    speeds = (0.6, 0.7, 0.9)
    gaits.load_gait("walk", speed_m_s=speeds[0])
    gaits.load_gait("walk", speed_m_s=speeds[1])
    gaits.load_gait("walk", speed_m_s=speeds[0])   # used again: now the most recent
    gaits.load_gait("walk", speed_m_s=speeds[2])   # a third: the least recent (0.7) goes
    assert len(GC._cache) == 2 and len(calls) == 3
    gaits.load_gait("walk", speed_m_s=speeds[0])
    assert len(calls) == 3   # kept
    gaits.load_gait("walk", speed_m_s=speeds[1])
    assert len(calls) == 4   # let go, generated again


def test_a_refused_input_is_refused_every_time():
    for _ in range(2):
        with pytest.raises(InputError):
            gaits.load_gait("walk", speed_m_s=5.0)
    assert len(GC._cache) == 0


def test_a_geometry_field_that_is_no_number_is_keyed_not_refused_by_the_key():
    """The key takes a field that is no number by its repr: refusing bad input is the
    generator's business, and the key must not fail first with an error of its own."""
    name = dataclasses.fields(generator.LegGeometry)[0].name
    g = dataclasses.replace(generator.LegGeometry(), **{name: "long"})
    assert GC.generated_key("walk", g, None, None) not in {GC.generated_key("walk", None, None, None),
                                                           GC.generated_key("walk", dataclasses.replace(g, **{name: "short"}), None, None)}
