"""The biped walks under every scheme; the energy totals close, order and regress."""
import dataclasses

import mujoco
import numpy as np
import pytest

from mckibben_biped.robot import results
from mckibben_biped.robot.binding import BindingError
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools import walking

GAITS = ("walk", "walk-slow", "walk-fast", "opensim")


def test_compare_walks_closes_and_bundle_is_cheapest(walk_compare):
    runs, out = walk_compare
    s = out["schemes"]
    assert set(s) == {"cylinder", "cylinder_independent", "single", "bundle"}
    for name, r in s.items():
        assert not r["fell"], name
        assert r["distance_m"] >= 10.0, name
        assert r["ledger_closure_rel"] < 1e-6, name
        assert r["mechanical_closure_rel"] <= 1e-6, name
        for jn, pj in r["per_joint"].items():
            assert pj["ledger_closure_rel"] < 1e-6, (name, jn)
            assert pj["mechanical_closure_rel"] <= 1e-6, (name, jn)
        assert r["supply_J"] >= r["mechanical_positive_J"]
        # second law, per muscle over the run: no more fluid out while lengthening than work in
        assert r["second_law_lengthening_ok"], name
        for m, v in r["lengthening"].items():
            assert v["fluid_out_J"] <= v["mechanical_in_J"] + 1e-9, (name, m)
        # every loss term is a loss
        for k in ("meter_in_throttling_J", "meter_out_throttling_J", "fiber_loss_J", "switching_loss_J",
                  "refill_J", "returned_J"):
            assert r[k] >= 0.0, (name, k)
    # The bundle is the cheapest. (The single muscle is not always below the servo cylinder:
    # with the torso carried by the hips it was seen to draw 2 % more than it on this gait.)
    assert s["bundle"]["supply_J"] < min(s["single"]["supply_J"], s["cylinder"]["supply_J"],
                                         s["cylinder_independent"]["supply_J"])
    assert s["cylinder_independent"]["supply_J"] < s["cylinder"]["supply_J"]
    assert out["best_cylinder"] == "cylinder_independent"
    # savings only between valid runs (on the default gait every scheme is valid, measured ratio
    # 0.94-1.00; the single muscle is checked in case it ever is not)
    assert s["bundle"]["valid"] and s["cylinder"]["valid"] and s["cylinder_independent"]["valid"]
    assert out["bundle_saving_vs_cylinder_pct"] > 50.0
    assert out["bundle_saving_vs_best_cylinder_pct"] == pytest.approx(
        100 * (1 - s["bundle"]["supply_J"] / s["cylinder_independent"]["supply_J"]))
    if not s["single"]["valid"]:
        assert out["bundle_saving_vs_single_pct"] is None and "single" in out["invalid_runs"]


def test_recruitment_does_not_chatter(walk_compare):
    """Goal: mean <= 10 changes/s per muscle on the default walk; no dwell below the valve's
    switching time (the controller holds each command for min_dwell_s >= switching time)."""
    b = walk_compare[1]["schemes"]["bundle"]
    assert b["recruitment_switches_per_s"] <= 10.0
    assert b["min_dwell_s"] >= b["switch_time_s"] - 1e-9
    assert b["min_dwell_s"] >= b["min_dwell_command_s"] - 1e-9


def test_mujoco_energy_split(walk_compare):
    """The actuators' work = change of MuJoCo's kinetic + potential energy + what contacts,
    damping and friction took; the last must be > 0, on the fluid side's basis (dissipated_J,
    the handed-over torques x qvel_k) and on the midpoint basis the body's kinetic energy takes
    (dissipated_midpoint_J, tests/robot/test_coupling_midpoint.py; larger by half the gap, by
    its definition, so not tested as such). actuator_work_J must meet the fluid side's own delivered -
    fiber_loss (p dV from the volume law, less the friction law's loss): the force law against
    the volume law's virtual work, to rounding (1e-9 of the positive work).
    The coupling gap (integrated - applied) is positive; half of it is energy the explicit
    coupling made for the body. Its bound, 1 % of the supply energy, is a ~2x margin over what
    `mckibben compare --json` measured on the default walk (16 s, dt = 1 ms): 36-49 J,
    0.17-0.56 % of the supply (docs/energetics.md has the table)."""
    for name, r in walk_compare[1]["schemes"].items():
        e = r["mujoco_energy"]
        fluid = r["delivered_J"] - r["fiber_loss_J"]
        assert e["actuator_work_J"] == pytest.approx(fluid, abs=1e-9 * r["mechanical_positive_J"]), name
        assert e["dissipated_J"] > 0.0, name
        assert e["dissipated_midpoint_J"] > 0.0, name
        assert abs(e["delta_kinetic_J"] + e["delta_potential_J"]) < 0.2 * e["actuator_work_J"], name
        assert 0.0 < r["coupling_gap_J"] < 1e-2 * r["supply_J"], name


def test_regression_totals(walk_compare):
    """Recorded here (MuJoCo 4.1.0, 2-core x86-64, `mckibben compare --json F`, the same runs
    as `cot-speed` at 0.8 m/s): default gait (0.8 m/s, 0.45 m steps, torso pitch free), 16 s,
    300 psi, 15 psi return, prompt recruitment (the default).

    Tolerance 3 %: the walk is a contact-rich closed loop, so a last-bit change in
    MuJoCo's solver or in libm moves the trajectory a little; the totals integrate
    16 000 steps and were seen to agree to far better than that between runs here.
    """
    s = walk_compare[1]["schemes"]
    recorded = {"cylinder": (21001.0, 12.78), "cylinder_independent": (10886.0, 12.78),
                "single": (21150.0, 12.22), "bundle": (8732.0, 12.07)}
    for name, (supply, dist) in recorded.items():
        assert s[name]["supply_J"] == pytest.approx(supply, rel=0.03), name
        assert s[name]["distance_m"] == pytest.approx(dist, rel=0.03), name


def test_regression_totals_standard_recruitment():
    """The standard rule (`prompt_recruitment=0`, `--recruitment standard`), which the README
    keeps beside the default as a comparison: recorded 7656 J, 12.53 m (bundle) and 20565 J,
    12.30 m (single) on the same gait, same tolerance. It is cheaper partly because it does not
    deliver the torque asked for (README, speed table); the closures and the second law hold."""
    recorded = {"single": (20565.0, 12.30), "bundle": (7656.0, 12.53)}
    for name, (supply, dist) in recorded.items():
        r = results.summary(walking.walk(RunConfig(gait="walk", actuation=name, prompt_recruitment=0)))
        assert r["valid"], (name, r["invalid_reasons"])
        assert r["supply_J"] == pytest.approx(supply, rel=0.03), name
        assert r["distance_m"] == pytest.approx(dist, rel=0.03), name
        assert r["ledger_closure_rel"] < 1e-6 and r["mechanical_closure_rel"] <= 1e-6, name
        assert r["second_law_lengthening_ok"], name


def test_deterministic():
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=3.0)
    a = results.summary(walking.walk(cfg))
    b = results.summary(walking.walk(cfg))
    for k in ("supply_J", "throttling_J", "mechanical_positive_J", "distance_m"):
        assert a[k] == b[k]


@pytest.mark.parametrize("gait", GAITS[1:])
def test_every_scheme_walks_ten_metres(gait):
    # walk-slow and walk-fast are the runs of `--gait walk --speed 0.5` and `1.0` (same speed,
    # step and duration; `cot-speed` gives the same totals). Each must walk validly: measured
    # ratio 0.96-1.01 at 0.5 m/s, 0.96-0.99 at 1.0 m/s, 0.93-0.95 on the OpenSim trial, mean slip
    # at most 0.014 m (README, walking table).
    for scheme in ("cylinder", "cylinder_independent", "single", "bundle"):
        res = walking.walk(RunConfig(gait=gait, actuation=scheme))
        s = results.summary(res)
        assert not s["fell"], (gait, scheme)
        assert s["valid"], (gait, scheme, s["invalid_reasons"])
        assert s["distance_m"] >= 10.0, (gait, scheme, s["distance_m"])
        assert s["ledger_closure_rel"] < 1e-6
        assert s["mechanical_closure_rel"] <= 1e-6
        assert s["second_law_lengthening_ok"]
        rms = s["tracking_rms_rad"]
        print(gait, scheme, {k: round(float(np.degrees(v)), 2) for k, v in rms.items()})
        # 8 deg for the generated gaits; the human trial's 0.61 m steps at 1.02 m/s load the ankle
        # (half the others' PD gain) more: measured 8.7-8.8 deg RMS at the ankles, so 10 deg there.
        assert max(rms.values()) < np.radians(10.0 if gait == "opensim" else 8.0)


def test_fibers_nest_monotonically():
    supply = {}
    for n in (1, 2, 3, 4, 6):
        res = walking.walk(RunConfig(gait="walk", actuation="bundle", fibers=n, duration_s=8.0))
        supply[n] = results.summary(res)["supply_J"]
    print("supply J by fibers:", {k: round(v) for k, v in supply.items()})
    # 1, 2 and 4 fibers: each level set contains the previous one, so cost falls.
    assert supply[1] > supply[2] > supply[4]
    assert supply[6] > 0 and supply[3] > 0


def test_compiled_matches_python_reference_over_a_gait_cycle():
    """The two callback paths through the same step agree to 1e-10 over one full cycle."""
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=1.2)
    fast = walking.walk(cfg)
    slow = walking.walk(dataclasses.replace(cfg, compiled=False))
    assert fast.log.shape == slow.log.shape
    scale = np.maximum(np.abs(fast.log).max(axis=0), 1.0)
    assert np.max(np.abs(fast.log - slow.log) / scale) < 1e-10, _debug_diff(fast.log, slow.log)
    assert np.allclose(fast.acc, slow.acc, rtol=1e-10, atol=1e-10)


def test_second_binding_refused_and_callbacks_restored():
    r = walking.runner(None)
    other = walking.runner(None, compiled=False)
    assert mujoco.get_mjcb_control() is None
    with r.binding:
        with pytest.raises(BindingError, match="one active model"):
            with other.binding:
                pass
    assert mujoco.get_mjcb_control() is None and mujoco.get_mjcb_act_bias() is None


def test_log_columns_hold_what_the_issue_names(walk_compare):
    cols = results.timeseries(walk_compare[0]["bundle"])
    for name in ("knee_r.angle_rad", "knee_r.ref_angle_rad", "knee_r.velocity_rad_s",
                 "knee_r.flexor.pressure_Pa", "knee_r.flexor.active_fibers", "knee_r.flexor.flow_m3_s",
                 "knee_r.supply_power_W", "knee_r.throttling_power_W", "knee_r.mechanical_power_W"):
        assert name in cols
    n = cols["knee_r.extensor.active_fibers"]
    assert set(np.unique(n)) <= {0, 1, 2, 3, 4} and n.max() >= 2


def _debug_diff(a, b):
    """(first differing row, its first differing columns, worst relative error), for the message."""
    scale = np.maximum(np.abs(a).max(axis=0), 1.0)
    err = np.abs(a - b) / scale
    row = int(np.argmax(err.max(axis=1) > 1e-12))
    return row, np.flatnonzero(err[row] > 1e-12)[:10], err.max()
