"""Tests of gaits/: OpenSim import, the embedded generator, CSV format, playback."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest


from mckibben_biped.actuators.errors import InputError  # noqa: E402
from mckibben_biped.gaits import (GAIT_NAMES, JOINTS, PRESETS, GaitCycle, LegGeometry, default_trial_dir,  # noqa: E402
                   generate, load_gait, load_opensim, load_opensim_moments, preset, read_gait_csv,
                   write_gait_csv)
from mckibben_biped.gaits import opensim as osim  # noqa: E402
from mckibben_biped.gaits.generator import (RIPPLE_MAX, TOE_AHEAD_OF_ANKLE_M, hip_advance, leg_fk,  # noqa: E402
                                            pendulum_ripple)

DEG = math.pi / 180


@pytest.fixture(scope="module")
def trial_dir():
    # The trial ships inside the package: no skip, a missing copy is a failure.
    return default_trial_dir()


@pytest.fixture(scope="module")
def trial(trial_dir):
    # the raw import: hips relative to the pelvis, as OpenSim gives them
    return osim.load_opensim(trial_dir / osim.IK_FILE, trial_dir / osim.GRF_FILE, include_pelvis_tilt=False)


def test_named_opensim_gait_is_the_trial_retargeted_at_its_froude_speed(trial):
    # `load_gait("opensim")` is what the robot plays: thighs to the vertical (pelvis tilt added,
    # the file has it), retargeted to the 0.84 m leg at the subject's Froude number, no hidden
    # speed factor: v_robot = v_subject * sqrt(0.84 / 0.88), the period scales the same way.
    named = load_gait("opensim")
    assert "default_speed_scale" not in named.meta
    k = math.sqrt(0.84 / (osim.SUBJECT01_THIGH_M + osim.SUBJECT01_SHANK_M))
    assert named.speed_m_s == pytest.approx(trial.speed_m_s * k, rel=1e-12)
    assert named.period_s == pytest.approx(trial.period_s * k, rel=1e-12)
    assert named.meta["include_pelvis_tilt"] and named.meta["events_from"] == "grf"
    tilted = osim.load_opensim(default_trial_dir() / osim.IK_FILE, include_pelvis_tilt=True)
    hip = JOINTS.index("hip_r")
    tilt = tilted.q_rad[:, hip] - trial.q_rad[:, hip]
    assert 4 * DEG < np.mean(tilt) < 12 * DEG       # the subject's pelvis is tilted 6-10 deg
    assert osim.load_opensim(default_trial_dir() / osim.IK_FILE).meta["include_pelvis_tilt"]  # auto: it has one


# ---------------------------------------------------------------- OpenSim --

def test_opensim_cycle_period_matches_heel_strikes(trial):
    # README: right heel strikes at about 0.618 s and 1.853 s -> 1.235 s.
    assert trial.meta["events_from"] == "grf"
    assert trial.meta["t_start_s"] == pytest.approx(0.618, abs=0.01)
    assert trial.period_s == pytest.approx(1.853 - 0.618, abs=0.05)


def test_opensim_ranges_in_robot_convention(trial):
    # README, one right stride: hip -29.9..+20.2 deg, knee -69.4..+4.6 deg in
    # OpenSim sign (robot: -4.6..69.4). Tolerance ~3 deg: the drift removal
    # shifts values by up to ~1 deg and the resampling moves the extremes.
    q = trial.q_rad / DEG
    knee, hip = q[:, JOINTS.index("knee_r")], q[:, JOINTS.index("hip_r")]
    assert -8 < knee.min() < 2 and 65 < knee.max() < 73
    assert -33 < hip.min() < -27 and 17 < hip.max() < 23


def test_opensim_speed_and_stance(trial):
    # A 1.0-1.6 m/s walk; the trial is on a treadmill, so pelvis_tx barely moves.
    assert 1.0 <= trial.speed_m_s <= 1.6
    assert trial.step_length_m == pytest.approx(trial.speed_m_s * trial.period_s / 2)
    assert abs(trial.meta["pelvis_tx_speed_m_s"]) < 0.1
    # Right stance from the GRF: 0.618 -> toe-off ~1.408 s, ~64% of the cycle.
    assert 0.58 < trial.duty_factor() < 0.70
    assert trial.right_stance[0] and not trial.right_stance[-1]


def test_opensim_cycle_is_periodic(trial):
    q0, qd0, _ = trial.sample(0.0)
    q1, qd1, _ = trial.sample(trial.period_s)
    np.testing.assert_allclose(q0, q1, atol=1e-12)
    np.testing.assert_allclose(qd0, qd1, atol=1e-9)


def test_opensim_kinematic_events_without_grf(trial_dir, tmp_path):
    # Only the IK file in a folder: heel strikes must come from kinematics.
    ik = tmp_path / osim.IK_FILE
    ik.write_text((trial_dir / osim.IK_FILE).read_text())
    c = load_opensim(ik)
    assert c.meta["events_from"] == "kinematics"
    assert c.period_s == pytest.approx(1.235, abs=0.02)
    assert c.meta["t_start_s"] == pytest.approx(0.618, abs=0.03)


def test_opensim_moments_per_kg(trial_dir, trial):
    # README peak moments over one right stride: hip 0.81, knee 0.89, ankle 1.79 N*m/kg.
    m = load_opensim_moments(trial_dir / osim.ID_FILE, body_mass_kg=72.6)
    sel = (m["time_s"] >= trial.meta["t_start_s"]) & (m["time_s"] <= trial.meta["t_end_s"])
    assert np.abs(m["hip_r"][sel]).max() == pytest.approx(0.81, abs=0.02)
    assert np.abs(m["knee_r"][sel]).max() == pytest.approx(0.89, abs=0.02)
    assert np.abs(m["ankle_r"][sel]).max() == pytest.approx(1.79, abs=0.02)
    assert m["ankle_r"][sel].min() < -1.7  # push-off is a plantarflexion (negative) moment
    with pytest.raises(InputError, match="body_mass_kg"):
        load_opensim_moments(trial_dir / osim.ID_FILE, body_mass_kg=0)


def _write_mot(path, in_degrees, period=1.2, duration=3.0):
    """Synthetic overground walk, pelvis_tx moving at 1 m/s."""
    t = np.arange(0, duration, 0.01)
    w = 2 * np.pi * t / period
    hip = 0.4 * np.sin(w)
    knee_os = -(0.5 + 0.4 * np.sin(w - 1.0))
    ankle = 0.1 * np.cos(w)
    cols = {"time": t, "pelvis_tilt": 0 * t, "pelvis_tx": 1.0 * t, "pelvis_ty": 0.9 + 0 * t,
            "hip_flexion_r": hip, "knee_angle_r": knee_os, "ankle_angle_r": ankle,
            "hip_flexion_l": -hip, "knee_angle_l": knee_os, "ankle_angle_l": -ankle}
    conv = {k: (np.rad2deg(v) if in_degrees and k not in ("time", "pelvis_tx", "pelvis_ty") else v)
            for k, v in cols.items()}
    lines = ["Coordinates", "version=1", f"nRows={t.size}", f"nColumns={len(cols)}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(cols)]
    lines += ["\t".join(f"{conv[k][i]:.10f}" for k in cols) for i in range(t.size)]
    path.write_text("\n".join(lines) + "\n")
    return hip, knee_os


@pytest.mark.parametrize("in_degrees", [False, True])
def test_opensim_in_degrees_flag(tmp_path, in_degrees):
    p = tmp_path / "synthetic_IK.mot"
    _write_mot(p, in_degrees)
    c = load_opensim(p)
    assert c.meta["in_degrees"] is in_degrees
    assert c.period_s == pytest.approx(1.2, abs=0.01)
    # Angles in rad either way, with the knee sign flipped: flexion positive.
    q = c.q_rad
    assert np.ptp(q[:, 0]) == pytest.approx(0.8, abs=0.01)
    assert q[:, 1].min() == pytest.approx(0.1, abs=0.01) and q[:, 1].max() == pytest.approx(0.9, abs=0.01)
    # pelvis_tx is in m and never converted: 1 m/s either way.
    assert c.meta["pelvis_tx_speed_m_s"] == pytest.approx(1.0, abs=1e-6)


def test_opensim_degrees_flagged_as_radians(tmp_path):
    p = tmp_path / "wrong_IK.mot"
    _write_mot(p, in_degrees=True)
    p.write_text(p.read_text().replace("inDegrees=yes", "inDegrees=no"))
    with pytest.raises(InputError, match="looks like degrees") as e:
        load_opensim(p)
    assert str(p) in str(e.value)


def test_opensim_missing_endheader(tmp_path):
    p = tmp_path / "bad.mot"
    p.write_text("time\thip_flexion_r\n0\t1\n")
    with pytest.raises(InputError, match="endheader") as e:
        load_opensim(p)
    assert str(p) in str(e.value)


def test_default_trial_dir_env(monkeypatch, tmp_path, trial_dir):
    d = tmp_path / osim.TRIAL_NAME
    d.mkdir()
    (d / osim.IK_FILE).write_text("x")
    monkeypatch.setenv("MCKIBBEN_DATA", str(tmp_path))
    assert default_trial_dir() == d
    monkeypatch.setenv("MCKIBBEN_DATA", str(tmp_path / "nowhere"))
    with pytest.raises(InputError, match="MCKIBBEN_DATA"):
        default_trial_dir()


def test_trial_ships_inside_the_package(monkeypatch):
    # A fresh clone without ../shared must still find the trial, with its attribution beside it.
    import mckibben_biped.gaits as g
    monkeypatch.delenv("MCKIBBEN_DATA", raising=False)
    d = default_trial_dir()
    assert Path(g.__file__).parent in d.parents
    for name in (osim.IK_FILE, osim.GRF_FILE, "README.md"):
        assert (d / name).is_file(), name
    assert "CC BY 3.0" in (d / "README.md").read_text()


# -------------------------------------------------------------- generator --

@pytest.fixture(scope="module", params=sorted(PRESETS))
def gen(request):
    name = request.param
    c = preset(name)
    return name, c, LegGeometry(hip_height_m=c.meta["hip_height_m"])


def test_generator_nominal_figures(gen):
    # Step from Alexander's relation: 1.15 L Fr^0.3 (0.449 m at 0.8 m/s, 0.339 m at 0.5 m/s, 0.513 m at 1.0 m/s).
    name, c, _ = gen
    p = PRESETS[name]
    v = p["speed_m_s"]
    assert c.speed_m_s == v
    assert c.step_length_m == pytest.approx(1.15 * 0.84 * (v * v / (9.81 * 0.84)) ** 0.3, rel=1e-12)
    assert {"walk": 0.449, "walk-slow": 0.339, "walk-fast": 0.513}[name] == pytest.approx(c.step_length_m, abs=1e-3)
    assert c.period_s == pytest.approx(2 * c.step_length_m / v)
    assert c.duty_factor() == pytest.approx(0.6, abs=1 / len(c.phase))


def test_generator_periodic_and_smooth(gen):
    _, c, _ = gen
    T = c.period_s
    for a, b in zip(c.sample(0.0), c.sample(T)):
        np.testing.assert_allclose(a, b, atol=1e-9)
    t = np.linspace(-0.1 * T, 1.1 * T, 4001)
    q, qd, qdd = c.sample(t)
    assert np.all(np.isfinite(qdd))
    # No kinks: the sampled path agrees with its own finite differences.
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(q, dt, axis=0)[1:-1], qd[1:-1], atol=0.02 * np.abs(qd).max())
    # qdd bounded: a kink would show as a spike far above the typical level.
    assert np.abs(qdd).max() < 10 * np.sqrt(np.mean(qdd ** 2))


def test_generator_left_is_right_half_a_cycle_later(gen):
    _, c, _ = gen
    t = np.linspace(0, c.period_s, 50)
    q, _, _ = c.sample(t)
    q_half, _, _ = c.sample(t + c.period_s / 2)
    np.testing.assert_allclose(q[:, 3:], q_half[:, :3], atol=1e-9)


def test_generator_stance_ankle_moves_back_as_the_hip_advances(gen):
    # The key property: relative to the hip, the stance ankle moves straight back exactly as
    # the hip advances (mean speed_m_s, the pendulum's ripple) at constant height, so the foot
    # stays still on the floor; the sole is level wherever the ankle is inside its range.
    _, c, g = gen
    ripple = c.meta["hip_speed_ripple"]
    assert 0.05 < ripple < RIPPLE_MAX   # an inverted pendulum slows in single support
    t = np.linspace(0, 0.6 * c.period_s, 400)
    q, qd, _ = c.sample(t)
    hip, knee, ankle = q[:, 0], q[:, 1], q[:, 2]
    x, z, pitch = leg_fk(hip, knee, ankle, g)
    # Ankle velocity from the joint rates (Jacobian of leg_fk).
    th, sh = hip, hip - knee
    vx = g.thigh_m * np.cos(th) * qd[:, 0] + g.shank_m * np.cos(sh) * (qd[:, 0] - qd[:, 1])
    vz = g.thigh_m * np.sin(th) * qd[:, 0] + g.shank_m * np.sin(sh) * (qd[:, 0] - qd[:, 1])
    _, dx, _ = hip_advance(t / c.period_s, 2 * c.step_length_m, ripple, 0.6)
    np.testing.assert_allclose(vx, -dx / c.period_s, rtol=3e-3, atol=2e-3 * c.speed_m_s)
    np.testing.assert_allclose(vz, 0.0, atol=2e-3 * c.speed_m_s)
    np.testing.assert_allclose(z, -(g.hip_height_m - g.ankle_height_m), atol=1e-4)
    inside = np.abs(ankle) < 0.75 - 1e-3      # below the saturation's band (generator._saturate)
    assert inside.mean() > 0.5
    np.testing.assert_allclose(pitch[inside], 0.0, atol=1e-4)
    assert np.abs(ankle).max() <= 0.8          # the joint's range, mjcf/biped.xml
    # Stance travel = one stride per cycle over the duty factor (plus the ripple), centred.
    assert x[0] == pytest.approx(-x[-1], abs=3e-3)
    assert x[0] - x[-1] == pytest.approx(hip_advance(0.6, 2 * c.step_length_m, ripple, 0.6)[0], abs=3e-3)


def test_hip_advance_covers_one_stride_per_cycle_and_per_step():
    # zero-mean ripple with a step's period: a cycle is a stride, half a cycle a step
    x, dx, _ = hip_advance(np.array([0.0, 0.5, 1.0]), 0.9, 0.2, 0.6)
    np.testing.assert_allclose(x, [0.0, 0.45, 0.9], atol=1e-12)
    ph = np.linspace(0, 1, 2001)
    _, dx, _ = hip_advance(ph, 0.9, 0.2, 0.6)
    assert dx.max() == pytest.approx(0.9 * 1.2) and dx.min() == pytest.approx(0.9 * 0.8, rel=1e-5)
    assert ph[np.argmin(dx)] == pytest.approx(0.3, abs=1e-3)   # slowest in mid single support


def test_pendulum_ripple_from_orbital_energy():
    # e = w^2 x_e^2 / (4 v^2): 0.8 m/s, 0.449 m step, hip 0.775 m -> x_e = 0.449*(0.6 - 0.2) = 0.1796 m
    g = LegGeometry(hip_height_m=0.775)
    assert pendulum_ripple(0.8, 0.449, g) == pytest.approx(9.81 / 0.775 * 0.1796 ** 2 / (4 * 0.64), rel=1e-3)
    assert pendulum_ripple(0.1, 0.449, g) == RIPPLE_MAX


def test_generator_swing_clears_floor_and_knee_bends_forward(gen):
    _, c, g = gen
    q = c.q_rad
    x, z, _ = leg_fk(q[:, 0], q[:, 1], q[:, 2], g)
    sole_height = z + g.hip_height_m - g.ankle_height_m
    assert sole_height.min() > -1e-9
    assert sole_height.max() == pytest.approx(g.foot_clearance_m, abs=1e-6)
    assert q[:, [1, 4]].min() >= g.knee_min_rad - 1e-9


def test_generator_swing_toe_clears_the_floor(gen):
    # The toe (0.17 m ahead of the ankle, at the sole's level) keeps at least half the sole's
    # lift above the floor through the swing (generator.toe_clear_pitch); before, the toes-down
    # pitch left it 0-2 mm up through the first 40 % of the 0.8 m/s swing and the foot dragged.
    _, c, g = gen
    q = c.q_rad
    x, z, pitch = leg_fk(q[:, 0], q[:, 1], q[:, 2], g)
    sole = z + g.hip_height_m - g.ankle_height_m
    toe = sole - (TOE_AHEAD_OF_ANKLE_M * np.sin(-pitch) - g.ankle_height_m * (1 - np.cos(pitch)))
    # where the ankle is below its saturation band (at 1.0 m/s early in swing it is not: the
    # joint's limit then points the toes down further; README, speed table)
    swing = ~np.asarray(c.right_stance) & (np.abs(q[:, 2]) < 0.75 - 1e-3)
    assert swing.sum() > 0.5 * (~np.asarray(c.right_stance)).sum()   # 58 % at 1.0 m/s, all at 0.5
    assert np.all(toe[swing] >= 0.5 * sole[swing] - 1e-6), (toe[swing] - 0.5 * sole[swing]).min()
    mid = swing & (sole > 0.9 * g.foot_clearance_m)
    assert toe[mid].min() > 0.02


def test_generator_rejects_infeasible_inputs():
    g = LegGeometry()
    with pytest.raises(InputError, match="step_length_m") as e:
        generate(0.8, g.max_step_m() + 0.05, g)
    assert "hip_height_m" in str(e.value)
    with pytest.raises(InputError, match="speed_m_s"):
        generate(0.0, 0.3)
    with pytest.raises(InputError, match="speed_m_s"):
        generate(-1.0, 0.3)
    with pytest.raises(InputError, match="duty_factor"):
        generate(0.5, 0.3, LegGeometry(duty_factor=0.5))
    with pytest.raises(InputError, match="hip_height_m"):
        generate(0.5, 0.3, LegGeometry(hip_height_m=1.2))
    # walk's step with the taller default hip does not fit: explicit geometry wins.
    with pytest.raises(InputError, match="step_length_m"):
        preset("walk-fast", LegGeometry())


# --------------------------------------------------------------- playback --

def test_speed_scale_and_table():
    c = preset("walk")
    t = np.linspace(0, 2, 7)
    q1, qd1, qdd1 = c.sample(t)
    q2, qd2, qdd2 = c.sample(t / 2, speed_scale=2.0)
    np.testing.assert_allclose(q2, q1, atol=1e-12)
    np.testing.assert_allclose(qd2, 2 * qd1, atol=1e-9)
    np.testing.assert_allclose(qdd2, 4 * qdd1, atol=1e-6)
    assert c.sample(0.3)[0].shape == (6,)
    c.sample(0.0, speed_scale=4.0)  # inclusive upper bound
    for bad in (0.25, 4.01, 0.0, float("nan")):
        with pytest.raises(InputError, match="speed_scale"):
            c.sample(0.0, speed_scale=bad)
    tab = c.table(100, speed_scale=1.25)
    assert tab["q"].shape == tab["qd"].shape == tab["qdd"].shape == (100, 6)
    assert tab["phase"].shape == (100,) and tab["phase"][0] == 0 and tab["phase"][-1] == 0.99
    assert tab["period_s"] == pytest.approx(c.period_s / 1.25)
    np.testing.assert_allclose(tab["q"], c.sample(tab["t_s"], 1.25)[0])
    assert tab["right_stance"].mean() == pytest.approx(0.6, abs=0.02)
    with pytest.raises(InputError, match="n"):
        c.table(2)


# -------------------------------------------------------------------- CSV --

def test_csv_round_trip(tmp_path):
    c = preset("walk-slow")
    p = write_gait_csv(c, tmp_path / "g.csv")
    assert [f.name for f in tmp_path.iterdir()] == ["g.csv"]  # no temp file left behind
    r = read_gait_csv(p)
    assert r.meta["csv_layout"] == "closed"
    assert r.period_s == pytest.approx(c.period_s, rel=1e-12)
    assert r.speed_m_s == c.speed_m_s and r.step_length_m == pytest.approx(c.step_length_m)
    np.testing.assert_allclose(r.phase, c.phase, atol=1e-12)
    np.testing.assert_array_equal(r.q_rad, c.q_rad)
    np.testing.assert_array_equal(r.right_stance, c.right_stance)
    assert load_gait(str(p)).name == "g"


def test_csv_open_layout_and_defaults(tmp_path):
    # Minimal file: no closing row, no stance, no speed; extra column ignored.
    n = 20
    t = np.arange(n) * 0.05
    rows = ["time_s," + ",".join(JOINTS) + ",comment"]
    for i in range(n):
        a = 0.3 * math.sin(2 * math.pi * i / n)
        rows.append(f"{t[i]}," + ",".join(f"{a + k * 0.1}" for k in range(6)) + ",x")
    p = tmp_path / "open.csv"
    p.write_text("\n".join(rows) + "\n")
    c = read_gait_csv(p)
    assert c.meta["csv_layout"] == "open"
    assert c.period_s == pytest.approx(1.0)  # 0.95 s span + one 0.05 s interval
    assert math.isnan(c.speed_m_s) and math.isnan(c.step_length_m)
    assert c.duty_factor() == pytest.approx(0.6)


def _good_rows(n=6):
    rows = [["time_s", *JOINTS]]
    for i in range(n):
        rows.append([f"{0.1 * i}"] + [f"{0.2 * math.sin(i + k)}" for k in range(6)])
    return rows


def _bad(kind):
    rows = _good_rows()
    if kind == "nan":
        rows[3][2] = "nan"
        return rows, "knee_r"
    if kind == "missing":
        return [[r[0], *r[2:]] for r in rows], "hip_r"
    if kind == "time":
        rows[4][0] = rows[2][0]
        return rows, "time_s"
    if kind == "degrees":
        for i, r in enumerate(rows[1:]):
            r[3] = f"{-5 + 15 * math.sin(i)}"  # ankle_r written in degrees: -20..+10
        return rows, "ankle_r"
    if kind == "empty":
        return [], "header"
    if kind == "short":
        return rows[:4], "rows"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["nan", "missing", "time", "degrees", "empty", "short"])
def test_csv_bad_input(tmp_path, kind):
    rows, field = _bad(kind)
    p = tmp_path / f"{kind}.csv"
    p.write_text("".join(",".join(r) + "\n" for r in rows))
    with pytest.raises(InputError) as e:
        read_gait_csv(p)
    msg = str(e.value)
    assert str(p) in msg and field in msg
    assert e.value.field == field and e.value.source == str(p)
    if kind == "degrees":
        assert "looks like degrees" in msg


# --------------------------------------------------------------- load_gait --

def test_load_gait_names_and_errors(tmp_path):
    assert set(GAIT_NAMES) == {"walk", "walk-slow", "walk-fast", "opensim"}
    for name in PRESETS:
        c = load_gait(name)
        assert isinstance(c, GaitCycle) and c.name == name
    with pytest.raises(InputError) as e:
        load_gait("jog")
    assert all(n in str(e.value) for n in GAIT_NAMES)
    with pytest.raises(InputError, match="file not found"):
        load_gait(str(tmp_path / "missing.csv"))


def test_load_gait_mot_path(trial_dir, trial):
    # the same trial given as a file plays exactly as the preset (same tilt, events, speed)
    c = load_gait(str(trial_dir / osim.IK_FILE))  # finds the GRF beside it
    named = load_gait("opensim")
    assert c.period_s == named.period_s and c.speed_m_s == named.speed_m_s
    np.testing.assert_array_equal(c.q_rad, named.q_rad)
