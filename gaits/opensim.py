"""Import one gait cycle from OpenSim storage files (.mot / .sto).

Format: a free-text header ending in a line `endheader`, with `key=value`
lines among it (we use `inDegrees`), then a whitespace-separated table whose
first row names the columns.

Mapping to the robot (see gaits.reference for the robot's signs):
    hip_flexion_r/l -> hip_r/l   (+)
    knee_angle_r/l  -> knee_r/l  (-: OpenSim's knee flexion is negative)
    ankle_angle_r/l -> ankle_r/l (+)

The cycle runs right heel strike to right heel strike. Heel strikes come from
the ground reaction file, named with --grf or else exactly `NAME_grf.mot` beside
`NAME_IK.mot` (grf_name), when there is one (right
vertical force rising through 20 N), else from the kinematics (the right
ankle's most forward point relative to the hip, about 15 ms early on the
shared trial). Linear drift between the two ends is removed so the cycle is
exactly periodic.

Speed: relative to the hip, a flat stance foot moves backward at the walking
speed, whether the subject walks overground or on a treadmill. We take the
mean of that backward speed over mid-stance (the middle half of right stance)
from planar leg kinematics with the subject's segment lengths. The pelvis_tx
displacement alone is wrong on a treadmill: the shared subject01 trial is one
(pelvis_tx stays near 0.6 m while the feet move backward at ~1 m/s), so it is
only recorded, as meta["pelvis_tx_speed_m_s"].
"""
from __future__ import annotations

import math
import os
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.io.files import read_text
from .checks import check_cycle
from .reference import JOINTS, GaitCycle

TRIAL_NAME = "opensim-walk-subject01"
IK_FILE = "subject01_walk_IK.mot"
ID_FILE = "subject01_walk_ID.sto"
GRF_FILE = "subject01_walk_grf.mot"

# (OpenSim column, sign) for each robot joint, in JOINTS order.
COORDS = {
    "hip_r": ("hip_flexion_r", +1.0), "knee_r": ("knee_angle_r", -1.0), "ankle_r": ("ankle_angle_r", +1.0),
    "hip_l": ("hip_flexion_l", +1.0), "knee_l": ("knee_angle_l", -1.0), "ankle_l": ("ankle_angle_l", +1.0),
}

GRF_THRESHOLD_N = 20.0   # above the force plate's noise, well below body weight
# subject01.osim (Gait10dof18musc, opensim-models): femur 0.3966 m x scale
# 1.14724 (knee at near extension), tibia knee->ankle 0.42506 m.
SUBJECT01_THIGH_M = 0.455
SUBJECT01_SHANK_M = 0.425
N_PHASE = 128            # samples per imported cycle (the trial has ~74 at 60 Hz)


def read_storage(path):
    """Parse an OpenSim storage file.

    Returns (header, columns, data): header is a dict of the `key=value`
    lines (keys lower-cased, plus "title" for the first line), columns a list
    of names, data an (n, len(columns)) float array, values exactly as in the
    file (no unit conversion).
    """
    path = Path(path)
    src = str(path)
    lines = read_text(path, "path", "a readable UTF-8 OpenSim .mot/.sto file").splitlines()
    header = {}
    end = None
    for i, raw in enumerate(lines):
        line = raw.strip()
        if line.lower() == "endheader":
            end = i
            break
        if i == 0 and "=" not in line:
            header["title"] = line
        elif "=" in line:
            k, v = line.split("=", 1)
            header[k.strip().lower()] = v.strip()
    if end is None:
        raise InputError("endheader", "missing", "a header ending in a line 'endheader'", source=src)
    body = [ln for ln in lines[end + 1:] if ln.strip()]
    if len(body) < 2:
        raise InputError("rows", max(len(body) - 1, 0), "a column-name row and at least one data row", source=src)
    columns = body[0].split()
    dup = [c for i, c in enumerate(columns) if c in columns[:i]]
    if dup:
        raise InputError("columns", dup[0], "each column named once", source=src, hint="duplicate column")
    first = end + 2    # the file's line number of body[1] if no blank lines come between
    rows = []
    for k, ln in enumerate(body[1:]):
        cells = ln.split()
        if len(cells) != len(columns):
            raise InputError("columns", len(cells), f"{len(columns)} values per row, one per column name",
                             source=src, hint=f"data row {k + 1}")
        try:
            rows.append([float(x) for x in cells])
        except ValueError as e:
            raise InputError("data", "non-numeric cell", "numbers only below the column row", source=src,
                             hint=f"data row {k + 1}: {e}") from None
    data = np.array(rows, dtype=float)
    bad = ~np.isfinite(data)
    if bad.any():   # NaN and Inf alike: the splines below would spread them over the whole cycle
        k, c = (int(v[0]) for v in np.nonzero(bad))
        raise InputError(columns[c], str(data[k, c]), "a finite number (no NaN or inf)", source=src,
                         hint=f"data row {k + 1} (about line {first + k})")
    return header, columns, data


def _in_degrees(header, src):
    flag = header.get("indegrees", "no").strip().lower()  # OpenSim's default is radians
    if flag not in ("yes", "no"):
        raise InputError("inDegrees", flag, "yes or no", source=src)
    return flag == "yes"


def _column(columns, data, name, src):
    try:
        return data[:, columns.index(name)]
    except ValueError:
        raise InputError(name, "missing", f"a column named {name}", source=src) from None


def _angle(columns, data, name, deg, src, optional=False):
    """An angle column in rad (translations like pelvis_tx are never passed here)."""
    if optional and name not in columns:
        return np.zeros(data.shape[0])
    a = _column(columns, data, name, src)
    a = np.deg2rad(a) if deg else a
    if np.ptp(a) > 2 * math.pi:
        raise InputError(name, f"range {np.ptp(a):.1f}", "angles spanning < 2*pi rad", source=src,
                         hint="looks like degrees: is inDegrees right?")
    return a


def _upward_crossings(t, f, threshold):
    """Times where f rises through threshold, linearly interpolated between samples."""
    above = f > threshold
    i = np.nonzero(~above[:-1] & above[1:])[0]
    w = (threshold - f[i]) / (f[i + 1] - f[i])
    return t[i] + w * (t[i + 1] - t[i])


def grf_name(kin_path) -> str:
    """The one ground-reaction file name taken beside a kinematics file without --grf.

    OpenSim's naming: `NAME_IK.mot` -> `NAME_grf.mot`; any other `NAME.ext` -> `NAME_grf.mot`.
    Nothing else beside the file is ever read (a stray `*grf*.mot` is ignored).
    """
    stem = Path(kin_path).stem
    base = stem[:-3] if stem.endswith("_IK") else stem
    return f"{base}_grf.mot"


def find_grf(kin_path):
    """The ground reaction file beside a kinematics file (exactly `grf_name`), or None."""
    kin_path = Path(kin_path)
    p = kin_path.with_name(grf_name(kin_path))
    return p if p.is_file() and p != kin_path else None


def _leg_x(thigh_abs, knee_os, l1, l2):
    """Ankle x ahead of the hip (m); thigh_abs from vertical, knee_os in OpenSim sign."""
    return l1 * np.sin(thigh_abs) + l2 * np.sin(thigh_abs + knee_os)


def load_opensim(path, grf_path=None, *, thigh_m=SUBJECT01_THIGH_M, shank_m=SUBJECT01_SHANK_M,
                 include_pelvis_tilt="auto", name="opensim") -> GaitCycle:
    """The subject's mean right-heel-strike-to-right-heel-strike cycle from an OpenSim IK file.

    Human angles in robot signs, at the subject's scale (gaits.retarget maps it to the robot).
    The file may start anywhere in the cycle and hold any number of cycles: every complete
    cycle between two right heel strikes is resampled over phase and the cycles are averaged
    (meta["n_cycles"]); the period is their mean.
    grf_path: ground reactions for the heel strikes and stance; None takes the file named
    exactly `grf_name(path)` beside `path` if there is one, else the events come from the
    kinematics (strike: the right ankle's most forward point relative to the hip; toe-off: its
    most backward point). meta["grf_path"] records which.
    thigh_m, shank_m: the subject's segment lengths, for the speed estimate, the kinematic
    events and the retargeting (defaults: subject01).
    include_pelvis_tilt: "auto" (True when the file has pelvis_tilt), True or False: add
    pelvis_tilt to the hips, i.e. keep each thigh's angle to the vertical, which is what the
    robot's upright trunk needs (the subject's pelvis is tilted 6-10 deg).
    """
    path = Path(path)
    src = str(path)
    for nm, v in (("--thigh-m", thigh_m), ("--shank-m", shank_m)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.2 <= v <= 0.7):
            raise InputError(nm, v, "[0.2, 0.7] m (an adult's segment)", source=src)
    header, cols, data = read_storage(path)
    deg = _in_degrees(header, src)
    t = _column(cols, data, "time", src)
    if np.any(np.diff(t) <= 0):
        raise InputError("time", "not increasing", "strictly increasing times", source=src)
    q_os = {j: _angle(cols, data, c, deg, src) for j, (c, _) in COORDS.items()}
    if include_pelvis_tilt == "auto":
        include_pelvis_tilt = "pelvis_tilt" in cols
    elif include_pelvis_tilt and "pelvis_tilt" not in cols:
        raise InputError("pelvis_tilt", "missing", "a pelvis_tilt column (or --pelvis-tilt off/auto)", source=src)
    tilt = _angle(cols, data, "pelvis_tilt", deg, src, optional=True)
    tx = _column(cols, data, "pelvis_tx", src) if "pelvis_tx" in cols else None  # m, never converted

    x_r = _leg_x(tilt + q_os["hip_r"], q_os["knee_r"], thigh_m, shank_m)
    if grf_path is None:
        grf_path = find_grf(path)
    events = "grf"
    if grf_path is not None:
        gsrc = str(grf_path)
        _, gcols, gdata = read_storage(grf_path)
        gt = _column(gcols, gdata, "time", gsrc)
        fy = _column(gcols, gdata, "ground_force_vy", gsrc)
        strikes = _upward_crossings(gt, fy, GRF_THRESHOLD_N)
    else:
        events = "kinematics"
        strikes = _kinematic_strikes(t, x_r)
    strikes = strikes[(strikes >= t[0]) & (strikes <= t[-1])]
    if strikes.size < 2:
        raise InputError("heel strikes", strikes.size, "two right heel strikes within the kinematics' time range",
                         source=str(grf_path or path), hint="the file must hold at least one full stride")

    phase = np.arange(N_PHASE) / N_PHASE
    sign = np.array([COORDS[j][1] for j in JOINTS])
    raw = np.column_stack([q_os[j] for j in JOINTS]) * sign
    if include_pelvis_tilt:
        raw[:, [0, 3]] += tilt[:, None]
    spline = CubicSpline(t, raw, axis=0)
    xs = CubicSpline(t, x_r)
    cycles, stances, speeds, drifts = [], [], [], []
    for t0, t1 in zip(strikes[:-1], strikes[1:]):
        t0, t1 = float(t0), float(t1)
        period = t1 - t0
        tq = t0 + phase * period
        q = spline(tq)
        drift = spline(t1) - spline(t0)
        q -= phase[:, None] * drift[None, :]  # end value now equals the start value
        if grf_path is not None:
            stance = np.interp(tq, gt, fy) > GRF_THRESHOLD_N
            stance[0] = True  # phase 0 is the heel strike itself (the force is at the threshold there)
        else:
            stance = phase < _kinematic_toe_off(xs(tq), phase)
        duty = float(np.mean(stance))
        # Mid-stance: the middle half of right stance, where the foot is flat.
        tm = np.linspace(t0 + 0.25 * duty * period, t0 + 0.75 * duty * period, 50)
        cycles.append(q), stances.append(stance), drifts.append(drift)
        speeds.append(-float(np.polyfit(tm, xs(tm), 1)[0]))
    periods = np.diff(strikes)
    q = np.mean(cycles, axis=0)
    stance = np.mean(stances, axis=0) >= 0.5
    stance[0] = True
    period = float(np.mean(periods))
    speed = float(np.mean(speeds))
    meta = {"t_start_s": float(strikes[0]), "t_end_s": float(strikes[-1]), "events_from": events,
            "grf_path": str(Path(grf_path).resolve()) if grf_path else None, "n_cycles": len(cycles),
            "cycle_periods_s": periods.tolist(), "cycle_speeds_m_s": speeds,
            "drift_removed_rad": dict(zip(JOINTS, np.mean(drifts, axis=0).tolist())), "in_degrees": deg,
            "thigh_m": thigh_m, "shank_m": shank_m, "include_pelvis_tilt": bool(include_pelvis_tilt)}
    if tx is not None:
        t0, t1 = float(strikes[0]), float(strikes[-1])
        meta["pelvis_tx_speed_m_s"] = float((np.interp(t1, t, tx) - np.interp(t0, t, tx)) / (t1 - t0))
    return check_cycle(GaitCycle(name=name, source=src, period_s=period, speed_m_s=speed,
                                 step_length_m=speed * period / 2.0, phase=phase, q_rad=q,
                                 right_stance=stance, meta=meta), src)


def _kinematic_toe_off(x_cycle, phase):
    """Toe-off ~ the ankle's most backward point relative to the hip (phase of the minimum)."""
    return float(phase[int(np.argmin(x_cycle))])


def _kinematic_strikes(t, x_r):
    """Right heel strikes ~ the ankle's most forward point relative to the hip."""
    from scipy.signal import find_peaks
    dt = float(np.median(np.diff(t)))
    # Strides last > 0.6 s; peaks must stand 10 cm above their surroundings.
    idx, _ = find_peaks(x_r, distance=max(1, int(0.6 / dt)), prominence=0.1)
    out = []
    for i in idx:  # parabolic refinement between samples
        if 0 < i < len(t) - 1:
            y0, y1, y2 = x_r[i - 1], x_r[i], x_r[i + 1]
            den = y0 - 2 * y1 + y2
            off = 0.5 * (y0 - y2) / den if den != 0 else 0.0
            out.append(t[i] + off * dt)
    return np.array(out)


def load_opensim_moments(path, body_mass_kg=None):
    """Joint moments from an OpenSim inverse-dynamics .sto, robot joints and signs.

    Returns a dict: "time_s" and one array per robot joint, in N*m (a moment
    that would flex the joint is positive), or N*m/kg if body_mass_kg is given.
    """
    src = str(path)
    _, cols, data = read_storage(path)
    out = {"time_s": _column(cols, data, "time", src).copy()}
    scale = 1.0
    if body_mass_kg is not None:
        m = float(body_mass_kg)
        if not (math.isfinite(m) and m > 0):
            raise InputError("body_mass_kg", body_mass_kg, "a mass > 0 kg", source=src)
        scale = 1.0 / m
    for j in JOINTS:
        c, sign = COORDS[j]
        out[j] = sign * scale * _column(cols, data, c + "_moment", src)
    return out


def default_trial_dir() -> Path:
    """The subject01 trial folder (CC BY 3.0, credit the OpenSim project).

    $MCKIBBEN_DATA (a folder containing opensim-walk-subject01/) overrides the
    copy that ships inside the package (gaits/data/, with its attribution).
    """
    env = os.environ.get("MCKIBBEN_DATA")
    if env:
        d = Path(env) / TRIAL_NAME
        if (d / IK_FILE).is_file():
            return d
        # An explicit setting that is wrong should not silently fall back.
        raise InputError("MCKIBBEN_DATA", env, f"a folder containing {TRIAL_NAME}/{IK_FILE}", source=str(d))
    return Path(str(resources.files("mckibben_biped.gaits").joinpath("data", TRIAL_NAME)))


def load_default_trial(**kw) -> GaitCycle:
    """The shared subject01 walking trial, as load_opensim gives it (CC BY 3.0, credit the
    OpenSim project). It plays on the robot at its own Froude-scaled speed (gaits.retarget)."""
    d = default_trial_dir()
    return load_opensim(d / IK_FILE, d / GRF_FILE, **kw)
