"""A pitch-free torso carried by the hips, and every run's validity measured."""
import math

import numpy as np
import pytest

from mckibben_biped.gaits import generator, write_gait_csv
from mckibben_biped.gaits.reference import GaitCycle
from mckibben_biped.robot import balance, layout as L, results, validity
from mckibben_biped.robot.model import default_model_path, load
from mckibben_biped.robot.run import SCHEMES, RunConfig
from mckibben_biped.tools import walking
from mckibben_biped.tools.cli.main import main


def test_balance_column_matches_layout():
    robot = load()
    m = robot.model
    assert balance.balance_col(robot.nact, m.nbody) == L.l_balance(robot.nact, m.nbody)
    assert L.l_balance(robot.nact, m.nbody) + L.BALANCE_COLS == L.log_cols(robot.nact, m.nbody)


def test_slip_metric_on_an_analytic_log():
    # One right stance of 0.3 s with the right foot loaded at 300 N while its body slides
    # 0.05 m forward at constant pitch: the metric gives 0.05 m; the unloaded left foot none.
    robot = load()
    m = robot.model
    n = 1000
    log = np.zeros((n, L.log_cols(robot.nact, m.nbody)))
    log[:, L.L_TIME] = np.arange(n) * 1e-3
    b = int(robot.leg_bodies[2])
    c = L.l_pose(robot.nact) + (b - 1) * L.POSE_STRIDE
    log[:, c + 3] = 1.0                       # identity quaternion
    loaded = slice(300, 600)
    log[loaded, L.l_touch(robot.nact)] = 300.0
    log[:, c] = np.clip((np.arange(n) - 300) / 300, 0, 1) * 0.05
    slips = validity.stance_slips(log, robot, robot.nact, m.nbody, 1e-3)
    assert slips == [pytest.approx(0.05, abs=1e-3)]
    # a 20 ms unloaded gap inside the stance is a bounce, not two stances
    log[450:470, L.l_touch(robot.nact)] = 0.0
    assert len(validity.stance_slips(log, robot, robot.nact, m.nbody, 1e-3)) == 1


@pytest.fixture(scope="module")
def slippery(tmp_path_factory):
    """The robot on a floor with friction 0.1 (everything else as built)."""
    text = default_model_path().read_text()
    assert text.count('friction="1.0 0.02 0.001"') == 1
    p = tmp_path_factory.mktemp("ice") / "ice.xml"
    p.write_text(text.replace('friction="1.0 0.02 0.001"', 'friction="0.1 0.02 0.001"'))
    return str(p)


def test_low_friction_run_slips_and_is_invalid(slippery):
    # The same gait and scheme on the normal floor and on ice: the metric must see the slip.
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=8.0)
    good = results.summary(walking.walk(cfg))
    ice = results.summary(walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=8.0,
                                                 model=slippery)))
    assert not ice["valid"]
    assert ice["invalid_reasons"]
    slip_ice, slip_good = ice["foot_slip_m_per_step"]["mean"], good["foot_slip_m_per_step"]["mean"]
    # either the feet slide under load or the robot falls/lags: the run cannot count
    assert (slip_ice > validity.MAX_MEAN_SLIP_M and slip_ice > 2 * slip_good) or ice["fell"] \
        or ice["distance_ratio"] < validity.MIN_DISTANCE_RATIO


@pytest.mark.parametrize("scheme", SCHEMES)
def test_free_pitch_walks_ten_metres(scheme):
    # The torso's pitch is free (the default); the hips carry it. Default gait, default duration.
    res = walking.walk(RunConfig(gait="walk", actuation=scheme))
    s = results.summary(res)
    assert s["boom_pitch"] == "free" and s["boom_moment_rms_Nm"] == 0.0
    assert not s["fell"], scheme
    assert s["distance_m"] >= 10.0, (scheme, s["distance_m"])
    # Measured ratio 1.00 (both cylinders), 0.98 (bundle), 0.96 (single), mean slip 0.010-0.016 m:
    # every scheme walks the default gait validly (README, walking table)
    assert s["valid"], (scheme, s["invalid_reasons"])
    # the torso really is free and really is held: it moves, but within a few degrees
    pitch = res.log[:, L.l_balance(res.robot.nact, res.robot.model.nbody)]
    assert 0.1 < s["torso_pitch_rms_deg"] < 3.0, s["torso_pitch_rms_deg"]
    assert np.max(np.abs(np.degrees(pitch))) < 15.0
    assert s["ledger_closure_rel"] < 1e-6


@pytest.mark.parametrize("scheme,speed", [("bundle", 0.5), ("single", 0.5), ("single", 1.5), ("cylinder", 1.5),
                                          ("cylinder_independent", 1.5)])
def test_free_pitch_walks_generated_gaits_validly(scheme, speed):
    # Measured (15 s at 0.5 m/s, the default 9 s at 1.5 m/s): bundle 0.5 m/s ratio 0.97, slip
    # 0.005 m; single 0.5 m/s 0.96, 0.011 m; single 1.5 m/s 1.04, 0.019 m (near the 0.02 m limit);
    # both cylinders 1.5 m/s 1.08, 0.010 m.
    res = walking.walk(RunConfig(gait="walk", actuation=scheme, speed_m_s=speed,
                                 duration_s=15.0 if speed < 1.0 else None))
    s = results.summary(res)
    assert s["nominal_speed_m_s"] == pytest.approx(speed)
    assert s["valid"], (scheme, speed, s["invalid_reasons"])
    assert 0.9 <= s["distance_ratio"] <= 1.1


def test_bundle_walks_1_5_m_s_validly():
    # Prompt recruitment (the default: each on/off valve keeps its own dwell, the level is
    # decided on the demand's envelope, actuators/bundle_valves.recruit_command): measured ratio 1.08,
    # mean slip 0.010 m, torso pitch 3.8 deg RMS, no fall.
    cfg = RunConfig(gait="walk", actuation="bundle", speed_m_s=1.5)
    assert cfg.prompt_recruitment == 1
    s = results.summary(walking.walk(cfg))
    assert s["valid"], s["invalid_reasons"]
    assert 0.9 <= s["distance_ratio"] <= 1.1 and not s["fell"]
    assert s["min_dwell_s"] >= s["min_dwell_command_s"] - 1e-9   # no valve reversed inside its dwell


@pytest.mark.xfail(strict=True, reason="the standard rule's bundle falls at 1.5 m/s (at 1.67 s, ratio 0.89, slip "
                   "0.047 m): its recruitment lags the demand (a low-passed rise, one dwell for the whole bundle) "
                   "while the crouched gait asks the hips and the stance knee for their capacity; the default "
                   "(prompt) rule walks it (previous case), as this rule does at 400 psi or with one fiber")
def test_standard_recruitment_bundle_walks_1_5_m_s_validly():
    s = results.summary(walking.walk(RunConfig(gait="walk", actuation="bundle", speed_m_s=1.5,
                                               prompt_recruitment=0)))
    assert s["valid"], s["invalid_reasons"]


@pytest.mark.parametrize("scheme", ["bundle", "cylinder_independent"])
def test_opensim_trial_given_as_a_file_walks_validly(scheme):
    # The shared trial's IK file, as a user would pass it (`--gait .../subject01_walk_IK.mot`):
    # the same gait as the `opensim` preset (tests/gaits/test_retarget.py), at its Froude-scaled
    # 1.02 m/s. Measured: bundle ratio 0.93, slip 0.013 m; cylinder_independent 0.95, 0.013 m.
    from mckibben_biped.gaits import opensim
    f = opensim.default_trial_dir() / opensim.IK_FILE
    s = results.summary(walking.walk(RunConfig(gait=str(f), actuation=scheme)))
    assert s["nominal_speed_m_s"] == pytest.approx(1.02, abs=0.01)
    assert s["valid"], (scheme, s["invalid_reasons"])
    assert s["distance_m"] >= 10.0


def test_locked_boom_reports_its_moment():
    free = results.summary(walking.walk(RunConfig(gait="walk", actuation="cylinder", duration_s=4.0)))
    locked = results.summary(walking.walk(RunConfig(gait="walk", actuation="cylinder", duration_s=4.0,
                                                    boom_pitch="locked")))
    assert free["boom_moment_rms_Nm"] == 0.0 and free["torso_pitch_rms_deg"] > 0.1
    # the stiff spring holds the pitch to a few hundredths of a degree while it supplies tens of N m
    assert locked["torso_pitch_rms_deg"] < 0.05
    assert locked["boom_moment_rms_Nm"] > 10.0


def _reversed_walk_csv(path):
    """The default gait played backwards in time: the robot walks backwards."""
    c = generator.preset("walk")
    q = np.roll(c.q_rad[::-1], 1, axis=0)
    rev = GaitCycle(name="back", source=str(path), period_s=c.period_s, speed_m_s=c.speed_m_s,
                    step_length_m=c.step_length_m, phase=c.phase, q_rad=q,
                    right_stance=np.roll(c.right_stance[::-1], 1))
    return write_gait_csv(rev, path)


def test_backwards_run_is_reported_as_such(tmp_path, capsys):
    # With the boom holding the pitch the robot walks the reversed gait backwards (~1.5 m in
    # 5 s, measured); with the pitch free it falls over backwards, which is invalid anyway.
    f = _reversed_walk_csv(tmp_path / "back.csv")
    s = results.summary(walking.walk(RunConfig(gait=str(f), actuation="cylinder", duration_s=5.0,
                                               boom_pitch="locked")))
    assert s["distance_m"] < 0 and s["moved_backwards"]
    assert s["cot"] is None and s["mechanical_cot"] is None
    assert not s["valid"] and "moved backwards" in s["invalid_reasons"]
    assert main(["walk", "--gait", str(f), "--actuation", "cylinder", "--duration", "5",
                 "--boom-pitch", "locked"]) == 0
    out = capsys.readouterr().out
    assert "moved backwards" in out and "inf" not in out


def test_compare_gives_no_saving_from_invalid_runs(tmp_path):
    f = _reversed_walk_csv(tmp_path / "back.csv")
    _, out = walking.compare(RunConfig(gait=str(f), duration_s=5.0, boom_pitch="locked"))
    assert not out["all_valid"] and set(out["invalid_runs"]) == set(SCHEMES)
    assert out["bundle_saving_vs_cylinder_pct"] is None and out["bundle_saving_vs_single_pct"] is None
    assert out["bundle_saving_vs_best_cylinder_pct"] is None
    lines = walking.table_lines(out)
    assert "no saving reported" in lines[-1] and "moved backwards" in lines[-1]
    assert not any("saves" in ln for ln in lines)
    assert math.isfinite(out["schemes"]["bundle"]["distance_ratio"])
