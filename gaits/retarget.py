"""Retarget a human gait cycle to the robot's legs.

Input: one human cycle (gaits.opensim.load_opensim: robot signs, subject's scale,
right heel strike at phase 0, the subject's speed and stance from ground reactions or
kinematics). Output: a robot GaitCycle that plays at its own, Froude-scaled speed.

1. Speed and time: dynamic similarity at equal Froude number v^2 / (g L) (Alexander and
   Jayes, J. Zool. 201, 1983): with k = L_robot / L_subject, v_robot = v_subject sqrt(k)
   and the period scales by sqrt(k). L is the leg length, thigh + shank.
2. Stance: the robot's stance ankle moves straight backwards relative to the hip at
   exactly v_robot, at ground height, for the subject's duty factor: a foot that does
   not slip when the hip moves at v_robot (as gaits.generator does). The hip height
   leaves the knee bent by generator.knee_end_rad at both ends of stance.
3. Swing: the subject's own ankle path relative to the hip (from its hip and knee angles
   and segment lengths), scaled by k. Forward: a cubic Hermite correction makes it start
   and end on the stance path with the stance velocity (C1 joins; the periodic spline of
   GaitCycle smooths the rest). Height: the subject's ankle height above its own ground
   (its mean stance-ankle depth), faded in and out by the swing bump and never below
   `clearance_m` in mid-swing. The joints come from the
   robot's two-link IK, so the hip and knee keep the subject's swing character.
4. Ankle: sole flat in stance; in swing the generator's rule (half the shank's lean,
   saturated at 20 deg), faded in and out. The subject's own swing ankle is not kept: its
   foot pitch after toe-off (30 deg toes down and more) belongs to a foot that rolls over its
   toes, which the robot's flat foot does not; played, the robot's ankle (half the PD gain of
   the others) lagged it by 10 deg RMS.
   A flat sole late in a crouched stance can ask for more dorsiflexion than the robot's ankle
   has (the subject01 trial: 0.96 rad against the joint's 0.8); there the reference saturates
   smoothly inside the joint range (`soft_limit`), i.e. the heel rises and the foot rolls on
   its toes, as a human foot does at terminal stance.
5. The robot is symmetric: its left leg plays the right leg's cycle half a period later.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mckibben_biped.actuators.errors import InputError
from .generator import LegGeometry, _lift_bump, ankle_path, hip_height_for, leg_fk, leg_ik, swing_foot_pitch
from .reference import GaitCycle

N_SAMPLES = 256                        # even: the left leg is an exact index shift
DUTY_LIMITS = (0.52, 0.75)             # a walk with double support; outside it the events are suspect


def froude_scale(subject_leg_m: float, robot_leg_m: float) -> float:
    """sqrt(L_robot / L_subject): the factor on speed and on period at equal Froude number."""
    return math.sqrt(robot_leg_m / subject_leg_m)


def _hermite(s, p0, v0, p1, v1):
    """Cubic on s in [0, 1] with value p0, slope v0 at 0 and p1, v1 at 1."""
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * p1
            + (s3 - s2) * v1)


ANKLE_LIMIT_MARGIN_RAD = 0.05   # the reference stays this far inside the joint's range
SOFT_LIMIT_KNEE = 0.9            # below this fraction of the limit the angle passes unchanged


def robot_joint_limit_rad(joint: str) -> float:
    """The symmetric range limit of a joint of the shipped MJCF (mjcf/biped.xml), rad."""
    import re
    from importlib import resources
    # read as text: the file's comments are MuJoCo's, not strict XML; gaits/ needs no MuJoCo
    text = resources.files("mckibben_biped.mjcf").joinpath("biped.xml").read_text()
    lo, hi = (float(v) for v in re.search(rf'<joint name="{joint}"[^>]*range="([^"]+)"', text).group(1).split())
    return min(-lo, hi)


def soft_limit(a, limit: float):
    """a unchanged up to SOFT_LIMIT_KNEE x limit, then saturating smoothly (C1, tanh) at +-limit."""
    a = np.asarray(a, dtype=float)
    a0 = SOFT_LIMIT_KNEE * limit
    over = np.abs(a) - a0
    sat = a0 + (limit - a0) * np.tanh(np.maximum(over, 0.0) / (limit - a0))
    return np.where(over > 0, np.sign(a) * sat, a)


def to_robot(human: GaitCycle, geometry: LegGeometry | None = None, clearance_m: float | None = None,
             name: str | None = None) -> GaitCycle:
    """The robot's cycle for a human cycle (see the module's notes)."""
    src = human.source
    l_thigh = float(human.meta.get("thigh_m", math.nan))
    l_shank = float(human.meta.get("shank_m", math.nan))
    if not (l_thigh > 0 and l_shank > 0):
        raise InputError("thigh_m/shank_m", (l_thigh, l_shank), "the subject's segment lengths > 0 m", source=src)
    v_s = float(human.speed_m_s)
    if not (math.isfinite(v_s) and v_s > 0.05):
        raise InputError("speed", v_s, "a forward walking speed > 0.05 m/s measured from the stance foot",
                         source=src, hint="are the knee/hip signs and --thigh-m/--shank-m right?")
    duty = human.duty_factor()
    if not (DUTY_LIMITS[0] <= duty <= DUTY_LIMITS[1]):
        raise InputError("stance duty factor", round(duty, 3), f"[{DUTY_LIMITS[0]}, {DUTY_LIMITS[1]}] (a walk)",
                         source=src, hint="heel strikes / toe-offs found in the file look wrong")
    g0 = geometry or LegGeometry()
    k = (g0.thigh_m + g0.shank_m) / (l_thigh + l_shank)
    scale_t = froude_scale(l_thigh + l_shank, g0.thigh_m + g0.shank_m)   # sqrt(k)
    v_r = v_s * scale_t
    period = human.period_s * scale_t
    step = v_r * period / 2.0
    hip = hip_height_for(step, replace(g0, duty_factor=duty)) if geometry is None else g0.hip_height_m
    if not math.isfinite(hip):
        raise InputError("step", round(step, 3), "a step the robot's leg can reach", source=src)
    g = replace(g0, duty_factor=duty, hip_height_m=hip)
    clearance = g.foot_clearance_m if clearance_m is None else float(clearance_m)

    n = N_SAMPLES
    phase = np.arange(n) / n
    x, z, stance = ankle_path(phase, v_r, step, g)   # stance part: the no-slip path
    depth = g.hip_height_m - g.ankle_height_m
    stride = 2.0 * step
    sw = ~stance
    s = (phase[sw] - duty) / (1.0 - duty)

    # the subject's right ankle relative to its hip, scaled to the robot's leg
    sub = LegGeometry(thigh_m=l_thigh, shank_m=l_shank)
    spl = human._spline
    qh = spl(phase)
    dqh = spl(phase, 1)   # per unit phase
    hx, hz, _ = leg_fk(qh[:, 0], qh[:, 1], qh[:, 2], sub)
    # d(x, z)/dphase of the subject's ankle by the chain rule on the planar leg
    th, sh = qh[:, 0], qh[:, 0] - qh[:, 1]
    dth, dsh = dqh[:, 0], dqh[:, 0] - dqh[:, 1]
    hdx = l_thigh * np.cos(th) * dth + l_shank * np.cos(sh) * dsh
    hdz = l_thigh * np.sin(th) * dth + l_shank * np.sin(sh) * dsh
    hx, hz, hdx, hdz = k * hx, k * hz, k * hdx, k * hdz
    # The swing's height is kept above the subject's own ground (its mean stance-ankle depth),
    # not relative to the hip: the robot walks lower (a crouch) than the subject.
    hz = hz - float(np.mean(hz[stance])) - depth
    # per unit of swing progress s the phase derivative scales by (1 - duty)
    fs = 1.0 - duty
    xs, zs = hx[sw], hz[sw]
    i0, i1 = np.nonzero(sw)[0][[0, -1]]
    a = stride * duty / 2.0
    # targets at lift-off (x=-a) and touch-down (x=+a), both moving back at the stance rate
    ex = _hermite(s, -a - hx[i0], (-stride - hdx[i0]) * fs, a - _wrap(hx, i1), (-stride - _wrap(hdx, i1)) * fs)
    xsw = xs + ex
    # Height: the subject's ankle height above its ground, faded to 0 at lift-off and
    # touch-down by the swing bump, and never below clearance_m in mid-swing.
    # (The subject's heel rises before its toe-off; the robot's flat stance foot cannot.)
    bump = _lift_bump(s)
    zsw = -depth + bump * np.maximum(zs + depth, clearance)
    lack = float(np.mean(bump * np.maximum(clearance - (zs + depth), 0.0)))
    x[sw], z[sw] = xsw, zsw
    hip_q, knee_q, ok = leg_ik(x, z, g)
    if not np.all(ok):
        raise InputError("swing path", f"{int(np.sum(~ok))} samples out of reach",
                         "a swing the robot's leg can follow", source=src,
                         hint="check --thigh-m / --shank-m against the subject")
    flat = knee_q - hip_q
    ankle = flat + np.where(stance, 0.0, _lift_bump(np.clip((phase - duty) / fs, 0, 1))
                            * swing_foot_pitch(hip_q - knee_q))
    ankle = soft_limit(ankle, robot_joint_limit_rad("ankle_r") - ANKLE_LIMIT_MARGIN_RAD)
    right = np.column_stack([hip_q, knee_q, ankle])
    left = np.roll(right, -n // 2, axis=0)
    meta = dict(human.meta)
    meta.update({"retarget": "gaits.retarget", "hip_height_m": hip, "duty_factor": duty,
                 "subject_speed_m_s": v_s, "subject_period_s": human.period_s, "leg_scale": k,
                 "froude_time_scale": scale_t, "swing_lift_added_mean_m": lack,
                 "froude_number": v_r * v_r / (9.81 * (g.thigh_m + g.shank_m))})
    return GaitCycle(name=name or human.name, source=src, period_s=period, speed_m_s=v_r, step_length_m=step,
                     phase=phase, q_rad=np.hstack([right, left]), right_stance=stance, meta=meta)


def _wrap(arr, i):
    """The value one sample after index i, where the cycle wraps to phase 1 == phase 0."""
    return arr[(i + 1) % arr.size]
