"""Retargeting human trials to the robot: events anywhere in the file, many cycles, no GRF,
Froude speed, a no-slip stance and a clear swing; bad files give one line and exit 2."""
import math

import numpy as np
import pytest

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.gaits import JOINTS, load_gait, opensim as osim, retarget
from mckibben_biped.gaits.generator import LegGeometry, leg_fk
from mckibben_biped.tools.cli.main import main

DEG = math.pi / 180
COLS = ["hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l", "knee_angle_l", "ankle_angle_l"]
SIGN = np.array([osim.COORDS[j][1] for j in JOINTS])


def _write_mot(path, t, q_robot, tilt=None):
    """An OpenSim .mot in degrees from robot-sign angles (rad), optionally with pelvis_tilt."""
    cols = ["time"] + COLS + (["pelvis_tilt"] if tilt is not None else [])
    data = [t] + [np.degrees(q_robot[:, k] * SIGN[k]) for k in range(6)]
    if tilt is not None:
        data.append(np.degrees(tilt))
    rows = np.column_stack(data)
    head = f"synthetic\nversion=1\nnRows={len(t)}\nnColumns={len(cols)}\ninDegrees=yes\nendheader\n"
    body = "\t".join(cols) + "\n" + "\n".join("\t".join(f"{v:.8f}" for v in r) for r in rows) + "\n"
    path.write_text(head + body)
    return path


@pytest.fixture(scope="module")
def human():
    # the shared trial's one GRF cycle, thighs to the vertical: the source of the synthetic files
    d = osim.default_trial_dir()
    return osim.load_opensim(d / osim.IK_FILE, d / osim.GRF_FILE, include_pelvis_tilt=True)


def _multi_cycle(human, n_periods, start_phase, scales=None, fs=100.0):
    """Angles of n_periods cycles starting at start_phase, cycle i scaled by scales[i] about its mean."""
    T = human.period_s
    t = np.arange(0.0, n_periods * T, 1.0 / fs)
    q, _, _ = human.sample(t + start_phase * T)
    if scales is not None:
        k = np.floor((t / T) + start_phase).astype(int)
        mean = human.q_rad.mean(axis=0)
        q = mean + (q - mean) * np.asarray(scales)[np.clip(k, 0, len(scales) - 1)][:, None]
    return t, q


def test_multi_cycle_file_starting_mid_swing_without_grf(human, tmp_path):
    # 4.5 periods starting at 75 % of the cycle (mid-swing), no GRF file beside it: the heel
    # strikes come from kinematics, every complete cycle between the first and the last strike
    # is used (at least 3), and their mean is the source cycle.
    t, q = _multi_cycle(human, 4.5, 0.75)
    f = _write_mot(tmp_path / "trial.mot", t, q)
    c = osim.load_opensim(f)
    assert c.meta["events_from"] == "kinematics" and c.meta["grf_path"] is None
    assert c.meta["n_cycles"] >= 3
    # every detected cycle lasts one source period (kinematic events are found to ~1 sample)
    np.testing.assert_allclose(c.meta["cycle_periods_s"], human.period_s, atol=0.02)
    # no pelvis_tilt column: auto leaves the hips as they are
    assert c.meta["include_pelvis_tilt"] is False
    # Averaged cycle = the source, up to the phase of the kinematic strike (the ankle's most
    # forward point lies ~15 ms before the GRF strike): compare after the best circular shift.
    err = min(np.max(np.abs(np.roll(c.q_rad, s, axis=0) - human.q_rad)) for s in range(-8, 9))
    assert err < 3 * DEG


def test_average_of_cycles_that_differ(human, tmp_path):
    # Starting mid-cycle, 4 periods: complete cycles 1, 2, 3 with amplitudes 1.0, 0.9, 1.1 about
    # the mean (the partial ones at the ends, 1.3, are left out). Their average has amplitude
    # 1.0 (to 3 %: the kinematic strike sits ~15 ms off the source's phase 0, so each averaged
    # cycle mixes a few samples of the next one); any single cycle would be 10 % off.
    t, q = _multi_cycle(human, 4.0, 0.5, scales=[1.3, 1.0, 0.9, 1.1, 1.3])
    f = _write_mot(tmp_path / "three.mot", t, q)
    c = osim.load_opensim(f)
    assert c.meta["n_cycles"] == 3
    knee = JOINTS.index("knee_r")
    assert np.ptp(c.q_rad[:, knee]) == pytest.approx(np.ptp(human.q_rad[:, knee]), rel=0.03)


def test_pelvis_tilt_flags(human, tmp_path):
    t, q = _multi_cycle(human, 2.5, 0.3)
    tilt = np.full_like(t, 8 * DEG)
    with_tilt = _write_mot(tmp_path / "tilt.mot", t, q, tilt)
    no_tilt = _write_mot(tmp_path / "notilt.mot", t, q)
    on = osim.load_opensim(with_tilt)                           # auto: the column is there
    off = osim.load_opensim(with_tilt, include_pelvis_tilt=False)
    assert on.meta["include_pelvis_tilt"] and not off.meta["include_pelvis_tilt"]
    hip = JOINTS.index("hip_r")
    assert np.mean(on.q_rad[:, hip] - off.q_rad[:, hip]) == pytest.approx(8 * DEG, abs=0.2 * DEG)
    with pytest.raises(InputError, match="pelvis_tilt"):
        load_gait(str(no_tilt), pelvis_tilt="on")


def test_retargeted_stance_does_not_slip_and_swing_clears(human):
    # Robot cycle: Froude speed, and relative to the hip the stance ankle moves straight back at
    # exactly that speed at ground height with the sole level; the swing clears the floor.
    c = retarget.to_robot(human)
    k = 0.84 / (osim.SUBJECT01_THIGH_M + osim.SUBJECT01_SHANK_M)
    assert c.speed_m_s == pytest.approx(human.speed_m_s * math.sqrt(k), rel=1e-12)
    assert c.period_s == pytest.approx(human.period_s * math.sqrt(k), rel=1e-12)
    g = LegGeometry(hip_height_m=c.meta["hip_height_m"])
    duty = c.meta["duty_factor"]
    t = np.linspace(0.02, duty - 0.02, 200) * c.period_s
    q, qd, _ = c.sample(t)
    x, z, pitch = leg_fk(q[:, 0], q[:, 1], q[:, 2], g)
    th, sh = q[:, 0], q[:, 0] - q[:, 1]
    vx = g.thigh_m * np.cos(th) * qd[:, 0] + g.shank_m * np.cos(sh) * (qd[:, 0] - qd[:, 1])
    # the periodic spline rounds the corners at lift-off and touch-down: 2 % of the cycle left out
    np.testing.assert_allclose(vx, -c.speed_m_s, rtol=0.02)
    np.testing.assert_allclose(z, -(g.hip_height_m - g.ankle_height_m), atol=2e-3)
    # the sole is level wherever the ankle can keep it so; beyond the joint's range the heel
    # rises (retarget.soft_limit), and the reference stays inside the range
    lim = retarget.robot_joint_limit_rad("ankle_r") - retarget.ANKLE_LIMIT_MARGIN_RAD
    level = np.abs(q[:, 1] - q[:, 0]) < retarget.SOFT_LIMIT_KNEE * lim
    assert level.mean() > 0.3      # this synthetic subject crouches deep: 41 % level
    np.testing.assert_allclose(pitch[level], 0.0, atol=0.02)
    assert np.all(np.abs(q[:, 2]) <= lim + 1e-9)
    ph = np.linspace(duty + 0.35 * (1 - duty), duty + 0.65 * (1 - duty), 50) * c.period_s
    qs, _, _ = c.sample(ph)
    _, zs, _ = leg_fk(qs[:, 0], qs[:, 1], qs[:, 2], g)
    assert np.min(zs + g.hip_height_m - g.ankle_height_m) >= g.foot_clearance_m - 1e-3


def test_file_and_preset_play_the_same(human):
    f = str(osim.default_trial_dir() / osim.IK_FILE)
    a, b = load_gait("opensim"), load_gait(f)
    assert a.speed_m_s == b.speed_m_s and a.period_s == b.period_s
    np.testing.assert_array_equal(a.q_rad, b.q_rad)


def _one_line(capsys, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    for n in needles:
        assert n in err[0], (n, err[0])


def test_bad_gait_files_one_line_exit_2(human, tmp_path, capsys):
    # half a stride: no two heel strikes
    t, q = _multi_cycle(human, 0.6, 0.1)
    short = _write_mot(tmp_path / "short.mot", t, q)
    assert main(["walk", "--gait", str(short), "--duration", "0.5"]) == 2
    _one_line(capsys, "short.mot", "heel strikes")
    # a file walked backwards (time reversed): the stance foot moves forwards, no speed
    t, q = _multi_cycle(human, 3.0, 0.0)
    back = _write_mot(tmp_path / "back.mot", t, q[::-1].copy())
    assert main(["walk", "--gait", str(back), "--duration", "0.5"]) == 2
    _one_line(capsys, "back.mot")
    # segment lengths outside an adult's
    assert main(["walk", "--gait", "opensim", "--thigh-m", "2", "--duration", "0.5"]) == 2
    _one_line(capsys, "--thigh-m")
    # speed on a recorded gait
    assert main(["walk", "--gait", "opensim", "--speed", "1.2", "--duration", "0.5"]) == 2
    _one_line(capsys, "--speed")


def test_retarget_scales_time_by_the_one_froude_rule(human, monkeypatch):
    """froude_scale keeps v^2 / (g L) equal, and to_robot takes its time scale from it (one
    definition): a different rule there changes the robot's period and speed by that rule."""
    ls, lr = osim.SUBJECT01_THIGH_M + osim.SUBJECT01_SHANK_M, 0.84
    v_s = human.speed_m_s
    v_r = v_s * retarget.froude_scale(ls, lr)
    assert v_r ** 2 / (9.81 * lr) == pytest.approx(v_s ** 2 / (9.81 * ls), rel=1e-12)
    base = retarget.to_robot(human)
    monkeypatch.setattr(retarget, "froude_scale", lambda subject, robot: 1.1 * math.sqrt(robot / subject))
    other = retarget.to_robot(human)
    assert other.period_s == pytest.approx(1.1 * base.period_s, rel=1e-12)
    assert other.speed_m_s == pytest.approx(1.1 * base.speed_m_s, rel=1e-12)
