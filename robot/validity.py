"""Did the run walk the gait it was given? Measured from the run's log only.

A cost of transport means something only for a run that walked its gait: no fall,
the distance the gait asks for (within 10 %), and stance feet that do not slide.

- nominal_distance_m: the gait's speed (as played) x the duration simulated;
- distance_ratio: distance travelled / nominal distance (negative: went backwards);
- foot_slip_m_per_step: for each stance of each foot (a stretch where its normal force
  exceeds LOADED_SHARE of the robot's weight), how far the sole's centre moved
  horizontally (its range of x over the stretch); mean and max over the stances that
  begin and end inside the run;
- torso_pitch_rms_deg, boom_moment_rms_Nm (0 with the pitch free).

valid = not fallen, distance_ratio >= MIN_DISTANCE_RATIO, mean slip <= MAX_MEAN_SLIP_M.
"""
from __future__ import annotations

import math

import numpy as np

from mckibben_biped.robot import layout as L

MIN_DISTANCE_RATIO = 0.9
MAX_MEAN_SLIP_M = 0.02
LOADED_SHARE = 0.1                 # of body weight: a foot carrying less is not "loaded"
SOLE_CENTRE_LOCAL_M = (0.06, 0.0, -0.045)   # foot_*_geom centre in the foot frame (mjcf/biped.xml)
G = 9.81
# A foot bouncing at touch-down crosses the threshold many times: unloaded gaps shorter
# than this join the stances on either side, and loaded blips shorter than it are no stance.
DEBOUNCE_S = 0.03


def _debounced(flag, n):
    """flag with False runs shorter than n filled, then True runs shorter than n removed."""
    f = flag.copy()
    for value in (False, True):
        edges = np.flatnonzero(np.diff(np.r_[0, (f == value).astype(np.int8), 0]))
        starts, ends = edges[::2], edges[1::2]
        for s, e in zip(starts, ends):
            if e - s < n and s > 0 and e < f.size:
                f[s:e] = not value
    return f


def _sole_x(log, c):
    """World x of the sole centre from a logged body pose (xpos, quaternion wxyz)."""
    x = log[:, c]
    w, qx, qy, qz = (log[:, c + 3 + i] for i in range(4))
    ox, oy, oz = SOLE_CENTRE_LOCAL_M
    # first row of the rotation matrix of a unit quaternion
    r00 = 1 - 2 * (qy * qy + qz * qz)
    r01 = 2 * (qx * qy - w * qz)
    r02 = 2 * (qx * qz + w * qy)
    return x + r00 * ox + r01 * oy + r02 * oz


def stance_slips(log, robot, nact: int, nbody: int, res_dt: float) -> list[float]:
    """Horizontal travel (m) of each loaded stance, both feet, in time order per foot."""
    thr = LOADED_SHARE * robot.mass_kg * G
    out = []
    for f, b in enumerate((robot.leg_bodies[2], robot.leg_bodies[5])):
        force = log[:, L.l_touch(nact) + f]
        x = _sole_x(log, L.l_pose(nact) + (int(b) - 1) * L.POSE_STRIDE)
        loaded = _debounced(force > thr, int(round(DEBOUNCE_S / res_dt)))
        edges = np.diff(loaded.astype(np.int8))
        starts = np.nonzero(edges == 1)[0] + 1
        ends = np.nonzero(edges == -1)[0] + 1
        for s in starts:   # only stances that start and end inside the run
            later = ends[ends > s]
            if later.size:
                seg = x[s:later[0]]
                out.append(float(seg.max() - seg.min()))
    return out


def metrics(res, distance_m: float) -> dict:
    """The validity block of summary.json for one RunResult."""
    robot = res.robot
    m = robot.model
    log = res.log
    duration = float(len(log) * res.dt)
    cyc, scale = res.cycle, res.config.speed_scale
    v = cyc.speed_m_s * scale if (scale is not None and math.isfinite(cyc.speed_m_s)) else math.nan
    nominal = v * duration
    ratio = distance_m / nominal if nominal > 0 else math.nan
    slips = stance_slips(log, robot, robot.nact, m.nbody, res.dt)
    c = L.l_balance(robot.nact, m.nbody)
    pitch = log[:, c + L.LB_PITCH]
    boom = log[:, c + L.LB_BOOM]
    out = {
        "nominal_speed_m_s": v,
        "nominal_distance_m": nominal,
        "distance_ratio": ratio,
        "moved_backwards": bool(distance_m < 0),
        "foot_slip_m_per_step": {"mean": float(np.mean(slips)) if slips else math.nan,
                                 "max": float(np.max(slips)) if slips else math.nan,
                                 "stances": len(slips)},
        "torso_pitch_rms_deg": float(np.degrees(np.sqrt(np.mean(pitch ** 2)))) if len(log) else 0.0,
        "boom_moment_rms_Nm": float(np.sqrt(np.mean(boom ** 2))) if len(log) else 0.0,
        "boom_pitch": res.config.boom_pitch,
    }
    reasons = invalid_reasons(res.fell, res.fall_time_s, out)
    out["valid"] = not reasons
    out["invalid_reasons"] = reasons
    return out


def invalid_reasons(fell: bool, fall_time_s, v: dict) -> list[str]:
    """Why a run does not count, one short phrase per failed condition ([] if valid)."""
    r = []
    if fell:
        r.append(f"fell at {fall_time_s:.2f} s" if fall_time_s is not None else "fell")
    ratio = v["distance_ratio"]
    if v["moved_backwards"]:
        r.append("moved backwards")
    if not math.isfinite(ratio):
        r.append("gait speed unknown: no nominal distance")
    elif ratio < MIN_DISTANCE_RATIO:
        r.append(f"distance_ratio {ratio:.3f} < {MIN_DISTANCE_RATIO}")
    slip = v["foot_slip_m_per_step"]["mean"]
    if not math.isfinite(slip):
        r.append("no complete stance")
    elif slip > MAX_MEAN_SLIP_M:
        r.append(f"mean foot slip {slip:.3f} m > {MAX_MEAN_SLIP_M} m")
    return r
