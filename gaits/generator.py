"""The project's own default gait: a parametric generator, no data file needed.

Idea: plan the ankle's path relative to the hip, then get the joint angles by
planar two-link inverse kinematics.

- Stance (first `duty_factor` of the cycle, from the right heel strike): the
  ankle moves straight backward exactly as the hip advances, at a constant depth
  below the hip, so the stance foot stays put on the floor (no slip). The hip
  advances at `speed_m_s` on average with the speed ripple of an inverted
  pendulum over the stance foot (`pendulum_ripple`, `hip_advance`): slower in
  single support, faster in double support, one stride per cycle.
- Swing: the ankle returns forward on a quintic that matches the stance
  position, velocity and acceleration at both ends, so the whole path is C2 and
  the periodic spline sees no kink. Matching the touchdown velocity means the
  foot lands with zero speed relative to the floor (a little swing-leg
  retraction, as humans do).
  The foot lifts on a C2 bump of height `foot_clearance_m` with a flat top.
- Ankle: sole parallel to the floor in stance; in swing it blends smoothly
  half-way towards neutral (0), saturated smoothly at SWING_TOES_DOWN_MAX_RAD,
  then back to flat before touchdown. Where the flat foot would need more
  dorsiflexion than the joint has (the deep crouch of long steps, >= 0.8 m/s),
  the angle saturates smoothly at the joint's limit (ANKLE_SOFT_LIMIT): the heel
  lifts a little instead of the reference running into the joint's stop.
- Left leg = right leg half a cycle later.

Because the path is C2 by construction, no low-pass smoothing is applied: it
would blur the stance segment and break the exact no-slip property.

Frames: x forward, z up, origin at the hip joint. A limb angle is measured
from straight down, positive when its lower end is forward of its upper end.
thigh = hip, shank = hip - knee, foot pitch (toes up) = hip - knee + ankle.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from mckibben_biped.actuators.errors import InputError
from .reference import GaitCycle


@dataclass(frozen=True)
class LegGeometry:
    """Leg dimensions (m) and the gait's posture parameters."""

    thigh_m: float = 0.42          # hip joint to knee joint
    shank_m: float = 0.42          # knee joint to ankle joint
    ankle_height_m: float = 0.06   # ankle joint above the sole
    hip_height_m: float = 0.86     # hip above the floor while walking: a crouch keeps the knee off its lock
    foot_clearance_m: float = 0.05 # sole lift at mid-swing
    duty_factor: float = 0.6       # fraction of the cycle each foot is on the ground
    knee_min_rad: float = math.radians(5.0)  # never straighter than this: a straight knee is singular for IK

    def validate(self, source=None):
        for name in ("thigh_m", "shank_m", "ankle_height_m", "hip_height_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(name, v, "a length > 0 m", source=source)
        if not (math.isfinite(self.foot_clearance_m) and 0 <= self.foot_clearance_m < self.hip_height_m):
            raise InputError("foot_clearance_m", self.foot_clearance_m,
                             f"[0, hip_height_m={self.hip_height_m}) m", source=source)
        # Walking needs double support (> 0.5); above 0.9 the swing is too short to be sane.
        if not (0.5 < self.duty_factor <= 0.9):
            raise InputError("duty_factor", self.duty_factor, "(0.5, 0.9]", source=source)
        if not (0 < self.knee_min_rad < math.radians(60)):
            raise InputError("knee_min_rad", self.knee_min_rad, "(0, 1.047) rad", source=source)
        depth = self.hip_height_m - self.ankle_height_m
        if not (0 < depth < self.max_reach_m()):
            raise InputError("hip_height_m", self.hip_height_m,
                             f"({self.ankle_height_m}, {self.ankle_height_m + self.max_reach_m():.4f}) m "
                             "(ankle must be reachable with the knee at knee_min_rad)", source=source)

    def max_reach_m(self) -> float:
        """Hip-to-ankle distance with the knee at its minimum flexion."""
        a, b = self.thigh_m, self.shank_m
        return math.sqrt(a * a + b * b + 2 * a * b * math.cos(self.knee_min_rad))

    def max_step_m(self) -> float:
        """Longest step whose stance fits under the hip (stance travel = 2*duty*step)."""
        depth = self.hip_height_m - self.ankle_height_m
        return math.sqrt(max(self.max_reach_m() ** 2 - depth ** 2, 0.0)) / self.duty_factor


# Step length against speed, as in human walking: Alexander's relation between relative
# stride length and Froude number, stride / h = 2.3 (v^2 / (g h))^0.3 (R. McN. Alexander,
# "Walking and running", American Scientist 72, 1984; h = leg length), so a step (half a
# stride) is 1.15 h Fr^0.3. For the 0.84 m leg: 0.34 m at 0.5 m/s, 0.45 m at 0.8 m/s,
# 0.51 m at 1.0 m/s, 0.65 m at 1.5 m/s.
ALEXANDER_K, ALEXANDER_EXP = 2.3, 0.3
G = 9.81
# Posture: the hip height is chosen so that the knee is still bent by knee_end_rad at both
# ends of stance (heel strike and toe-off, where the leg is longest). Measured on the
# free-pitch robot under every scheme: with the knee near straight at the ends (the old
# fixed 0.84 m hip) the stance knee tracks poorly, touch-down comes early and the feet drag
# backwards, so the robot made ~88 % of the nominal distance. Longer steps need a deeper
# crouch (a fixed 40 deg fails on the 0.65 m steps of 1.5 m/s; 65 deg makes the feet slide
# forwards on the 0.34 m steps of 0.5 m/s), so the knee angle grows with the half stance
# travel a relative to the leg L: 40 deg at a/L = 0.24 (0.5 m/s) + 114 deg per unit of a/L,
# i.e. 49 deg at 0.8 m/s, 55 deg at 1.0 m/s, 65 deg at 1.5 m/s, within [40, 70] deg.
# (This rule was found with a constant-speed hip; most of the 88 % came from that reference,
# which the pendulum ripple below removes: 0.96-1.0 of the distance at 0.5-1.0 m/s.)
KNEE_END_MIN_RAD = math.radians(40.0)
KNEE_END_MAX_RAD = math.radians(70.0)
KNEE_END_A0 = 0.24
KNEE_END_PER_A = math.radians(114.0)


def knee_end_rad(half_travel_m: float, leg_m: float) -> float:
    """Knee flexion at both ends of stance for a half stance travel (see above)."""
    k = KNEE_END_MIN_RAD + KNEE_END_PER_A * (half_travel_m / leg_m - KNEE_END_A0)
    return min(max(k, KNEE_END_MIN_RAD), KNEE_END_MAX_RAD)


def step_for_speed(speed_m_s: float, leg_m: float) -> float:
    """Human-like step length (m) for a speed and a leg length (Alexander 1984)."""
    fr = speed_m_s * speed_m_s / (G * leg_m)
    return 0.5 * ALEXANDER_K * leg_m * fr ** ALEXANDER_EXP


def hip_height_for(step_length_m: float, geometry: "LegGeometry") -> float:
    """Hip height that leaves the knee bent by knee_end_rad at both ends of stance."""
    g = geometry
    half = g.duty_factor * step_length_m          # half the stance travel
    knee = knee_end_rad(half, g.thigh_m + g.shank_m)
    reach = math.sqrt(g.thigh_m ** 2 + g.shank_m ** 2 + 2 * g.thigh_m * g.shank_m * math.cos(knee))
    if half >= reach:
        return float("nan")
    return math.sqrt(reach * reach - half * half) + g.ankle_height_m


# Named presets: a speed each; the step follows from step_for_speed and the posture from
# hip_height_for. None of them hides a speed factor: each plays at its own speed.
PRESETS = {
    "walk": dict(speed_m_s=0.8),
    "walk-slow": dict(speed_m_s=0.5),
    "walk-fast": dict(speed_m_s=1.0),
}

# Ankle saturation (see the module's notes): unchanged up to the joint's limit minus the
# retargeting's margin (gaits.retarget.ANKLE_LIMIT_MARGIN_RAD), then smoothly at the limit.
# Without it the 1.5 m/s reference asked 0.95 rad of a +-0.8 rad joint (refused as a range
# error); 0.8 and 1.0 m/s asked 0.85 and 0.91 rad and played against the joint's stop.
ANKLE_SOFT_LIMIT = True
# Swing toe clearance (toe_clear_pitch): the foot's toe (mjcf/biped.xml foot_*_geom: 0.17 m
# ahead of the ankle) keeps at least half the sole's lift above the floor.
TOE_AHEAD_OF_ANKLE_M = 0.17
TOE_CLEARANCE_SHARE = 0.5
RIPPLE_MAX = 0.4   # a guard: the profile's slowest point stays above 60 % of the mean speed
SWING_TOES_DOWN_MAX_RAD = math.radians(20.0)   # the 0.17 m toe then drops at most 6 cm below the ankle's lift
N_SAMPLES = 256  # per cycle; even, so the left leg is an exact index shift


def _smoothstep5(u):
    """0 -> 1 with zero slope and curvature at both ends (C2 joins)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def _lift_bump(s, rise=0.3):
    """Flat-topped C2 bump on swing progress s in [0, 1]: 0 at the ends, 1 in the middle.

    A quick rise matters: the foot overshoots the stance range slightly at
    both ends of swing (velocity matching), and must be off the floor there.
    """
    return np.minimum(_smoothstep5(s / rise), _smoothstep5((1.0 - s) / rise))


def _swing_x(s, a, c):
    """Quintic from x=-a to x=+a with slope -c and zero curvature at both ends.

    -a - c*s is the stance motion continued; the min-jerk term adds the
    forward return without disturbing the end slopes or curvatures.
    """
    return -a - c * s + (2.0 * a + c) * _smoothstep5(s)


def _quintic_hermite(s, x0, d0, c0, x1, d1, c1):
    """The quintic on s in [0, 1] with value, slope and curvature x0, d0, c0 at 0 and x1, d1, c1 at 1."""
    s2, s3 = s * s, s * s * s
    s4, s5 = s3 * s, s3 * s2
    return ((1 - 10 * s3 + 15 * s4 - 6 * s5) * x0 + (s - 6 * s3 + 8 * s4 - 3 * s5) * d0
            + (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5) * c0 + (0.5 * s3 - s4 + 0.5 * s5) * c1
            + (-4 * s3 + 7 * s4 - 3 * s5) * d1 + (10 * s3 - 15 * s4 + 6 * s5) * x1)


def pendulum_ripple(speed_m_s: float, step_length_m: float, geometry: "LegGeometry") -> float:
    """Relative speed ripple of the hip that an inverted pendulum over the stance foot asks for.

    In single support the body is an inverted pendulum on the stance foot (the foot's centre
    of pressure can move only a few cm about the ankle): it slows down while it rises to the
    foot and speeds up after it. Its orbital energy v^2/2 - w^2 x^2/2 (w^2 = g/h, h the hip
    height, x the hip's distance from the ankle) is constant, so between the edges of single
    support (|x| = x_e) and its middle (x = 0) v_e^2 - v_m^2 = w^2 x_e^2. A first-harmonic
    profile v (1 + e cos) with v_e = v (1 + e), v_m = v (1 - e) gives e = w^2 x_e^2 / (4 v^2).
    A reference that asks for a constant speed instead makes every stance a fight the ankle
    loses (measured: the free-pitch robot fell up to 0.2 m behind its reference in each
    stance and made 88-94 % of the distance, with a limp).
    """
    g = geometry
    stride = 2.0 * step_length_m
    a = stride * g.duty_factor / 2.0
    x_e = a - stride * (g.duty_factor - 0.5)   # hip to stance ankle as the other foot lifts
    w2 = G / g.hip_height_m
    return min(w2 * x_e * x_e / (4.0 * speed_m_s * speed_m_s), RIPPLE_MAX)


def hip_advance(phase, stride_m, ripple, duty_factor):
    """Hip's forward travel (m) from phase 0, with its derivatives per unit phase (m, m, m).

    Speed per unit phase stride (1 + ripple cos(4 pi (phase - p0))): fastest in the middle
    of each double support (p0 = (duty - 1/2) / 2), slowest in the middle of each single
    support; the ripple has a step's period and zero mean, so a cycle covers one stride.
    """
    p0 = 0.5 * (duty_factor - 0.5)
    k = 4.0 * math.pi
    ph = np.asarray(phase, dtype=float)
    x = stride_m * (ph + ripple / k * (np.sin(k * (ph - p0)) - math.sin(-k * p0)))
    dx = stride_m * (1.0 + ripple * np.cos(k * (ph - p0)))
    ddx = -stride_m * ripple * k * np.sin(k * (ph - p0))
    return x, dx, ddx


def ankle_path(phase, speed_m_s, step_length_m, geometry, ripple: float = 0.0):
    """Right ankle position (x, z) relative to the hip, in m, at phases in [0, 1).

    ripple: the hip's relative speed ripple (pendulum_ripple; 0: constant speed). The stance
    ankle moves back exactly as the hip advances (no slip) and the swing is the quintic that
    matches the stance's position, slope and curvature at both ends.
    """
    g = geometry
    phase = np.asarray(phase, dtype=float)
    stride = 2.0 * step_length_m
    beta = g.duty_factor
    depth = g.hip_height_m - g.ankle_height_m
    stance = phase < beta
    s = np.clip((phase - beta) / (1.0 - beta), 0.0, 1.0)
    if ripple == 0.0:
        a = stride * beta / 2.0           # half the stance travel
        # Per unit of phase the ankle moves back by one stride (v*T = stride);
        # per unit of swing progress s that is stride*(1-beta).
        x = np.where(stance, a - stride * phase, _swing_x(s, a, stride * (1.0 - beta)))
    else:
        xb, db, cb = (float(v) for v in hip_advance(beta, stride, ripple, beta))
        _, d0, c0 = (float(v) for v in hip_advance(0.0, stride, ripple, beta))
        half = 0.5 * xb                   # stance centred under the hip
        xh = hip_advance(phase, stride, ripple, beta)[0]
        sw = 1.0 - beta                   # d(phase)/ds
        x = np.where(stance, half - xh, _quintic_hermite(s, -half, -db * sw, -cb * sw * sw,
                                                         half, -d0 * sw, -c0 * sw * sw))
    z = -depth + np.where(stance, 0.0, g.foot_clearance_m * _lift_bump(s))
    return x, z, stance


def leg_ik(x, z, geometry):
    """Hip and knee angles (rad) that put the ankle at (x, z) from the hip, knee forward.

    Returns (hip, knee, ok) where ok is False where the point is out of reach
    (beyond knee_min_rad straightness or too close).
    """
    l1, l2 = geometry.thigh_m, geometry.shank_m
    r2 = x * x + z * z
    r = np.sqrt(r2)
    c_knee = (r2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)   # cos of the knee's deviation from straight
    ok = (c_knee <= math.cos(geometry.knee_min_rad) + 1e-12) & (c_knee >= -1.0)
    knee = np.arccos(np.clip(c_knee, -1.0, 1.0))
    # Angle of the hip->ankle line from straight down (forward positive), plus
    # the angle the thigh sits ahead of that line so the knee points forward.
    line = np.arctan2(x, -z)
    c_off = (l1 * l1 + r2 - l2 * l2) / (2 * l1 * np.maximum(r, 1e-12))
    hip = line + np.arccos(np.clip(c_off, -1.0, 1.0))
    return hip, knee, ok


def leg_fk(hip, knee, ankle, geometry):
    """Ankle (x, z) relative to the hip, and the foot pitch (rad, toes up > 0)."""
    thigh = np.asarray(hip, dtype=float)
    shank = thigh - knee
    x = geometry.thigh_m * np.sin(thigh) + geometry.shank_m * np.sin(shank)
    z = -geometry.thigh_m * np.cos(thigh) - geometry.shank_m * np.cos(shank)
    return x, z, shank + ankle


def _saturate(a, limit, band):
    """a unchanged up to limit - band, then saturating smoothly (C1, tanh) at +-limit."""
    a = np.asarray(a, dtype=float)
    over = np.abs(a) - (limit - band)
    return np.where(over > 0, np.sign(a) * (limit - band + band * np.tanh(np.maximum(over, 0.0) / band)), a)


def swing_foot_pitch(shank_rad):
    """Foot pitch in mid-swing (rad, toes up > 0): half the shank's lean, saturated smoothly
    (tanh, so the reference stays C-infinity) at SWING_TOES_DOWN_MAX_RAD either way."""
    lim = SWING_TOES_DOWN_MAX_RAD
    return lim * np.tanh(0.5 * np.asarray(shank_rad) / lim)


def toe_clear_pitch(pitch_rad, lift_m):
    """The swing foot's pitch (rad, toes up > 0), its toes-down part limited smoothly so that
    the toe stays at least TOE_CLEARANCE_SHARE of the sole's lift above the floor.

    The toe, TOE_AHEAD_OF_ANKLE_M ahead of the ankle, drops by about that times sin(pitch)
    when the toes point down; half the shank's lean (swing_foot_pitch) put it within 0-2 mm
    of the floor through the first 40 % of the 0.8 m/s swing (the sole only 0-3 cm up), and at
    1.5 m/s the cylinders' feet slid 0.022 m per step (0.010 m with this limit). tanh keeps the
    pitch smooth; with no lift (the ends of swing) the foot is flat.
    """
    pitch = np.asarray(pitch_rad, dtype=float)
    room = np.arcsin(np.clip(TOE_CLEARANCE_SHARE * np.asarray(lift_m, dtype=float) / TOE_AHEAD_OF_ANKLE_M,
                             0.0, 1.0))
    safe = np.where(room > 0.0, room, 1.0)
    down = np.where(room > 0.0, -room * np.tanh(np.maximum(-pitch, 0.0) / safe), 0.0)
    return np.where(pitch < 0.0, down, pitch)


def generate(speed_m_s: float, step_length_m: float, geometry: LegGeometry | None = None,
             name: str = "generated", n_samples: int = N_SAMPLES) -> GaitCycle:
    """Build the periodic cycle for a commanded speed and step length."""
    g = geometry or LegGeometry()
    src = "gaits.generator"
    g.validate(source=src)
    v = float(speed_m_s)
    if not (math.isfinite(v) and 0 < v <= 3.0):
        raise InputError("speed_m_s", speed_m_s, "(0, 3] m/s (a walk)", source=src)
    step = float(step_length_m)
    max_step = g.max_step_m()
    if not (math.isfinite(step) and 0.02 <= step <= max_step):
        raise InputError("step_length_m", step_length_m,
                         f"[0.02, {max_step:.3f}] m for this leg at hip_height_m={g.hip_height_m}",
                         source=src, hint="step too long for the leg: shorten it or lower hip_height_m")
    n = int(n_samples)
    if n < 16 or n % 2:
        raise InputError("n_samples", n_samples, "an even integer >= 16", source=src)

    period = 2.0 * step / v
    if not (0.2 <= period <= 5.0):
        raise InputError("speed_m_s", speed_m_s,
                         f"a value giving a period 2*step/speed in [0.2, 5] s (got {period:.3f} s)", source=src)
    phase = np.arange(n) / n
    ripple = pendulum_ripple(v, step, g)
    x, z, stance = ankle_path(phase, v, step, g, ripple)
    hip, knee, ok = leg_ik(x, z, g)
    if not np.all(ok):
        # Stance fits (checked above) but the swing's end overshoot does not.
        raise InputError("step_length_m", step_length_m,
                         f"a shorter step: the swing path leaves the leg's reach at hip_height_m={g.hip_height_m}",
                         source=src, hint="lower hip_height_m or raise foot_clearance_m")
    flat = knee - hip                  # ankle angle that keeps the sole level
    s = np.clip((phase - g.duty_factor) / (1.0 - g.duty_factor), 0.0, 1.0)
    # Half-way to neutral in mid-swing: fully neutral would point the toes
    # down by the whole shank lean and scuff them; fully flat would need
    # large dorsiflexion. Both ends of swing stay flat for a level landing.
    # The toes point down by at most SWING_TOES_DOWN_MAX_RAD: on long, fast steps the shank
    # leans back 80 deg and half of that put the toe on the floor through the whole swing
    # (measured at 1.5 m/s: toe height 0.000-0.02 m, the robot tripped and fell).
    ankle = flat + np.where(stance, 0.0, toe_clear_pitch(_lift_bump(s) * swing_foot_pitch(hip - knee),
                                                          g.foot_clearance_m * _lift_bump(s)))
    if ANKLE_SOFT_LIMIT:
        from .retarget import ANKLE_LIMIT_MARGIN_RAD, robot_joint_limit_rad
        ankle = _saturate(ankle, robot_joint_limit_rad("ankle_r"), ANKLE_LIMIT_MARGIN_RAD)
    right = np.column_stack([hip, knee, ankle])
    left = np.roll(right, -n // 2, axis=0)  # left(phase) = right(phase + 1/2)
    q = np.hstack([right, left])
    return GaitCycle(
        name=name,
        source=f"{src}: speed_m_s={v}, step_length_m={step}, geometry={asdict(g)}",
        period_s=period,
        speed_m_s=v,
        step_length_m=step,
        phase=phase,
        q_rad=q,
        right_stance=stance,
        meta={"generator": "gaits.generator", "geometry": asdict(g), "hip_speed_ripple": ripple,
              "hip_speed_peak_phase": 0.5 * (g.duty_factor - 0.5),
              "hip_height_m": g.hip_height_m, "duty_factor": g.duty_factor},
    )


def for_speed(speed_m_s: float, step_length_m: float | None = None, geometry: LegGeometry | None = None,
              name: str = "generated") -> GaitCycle:
    """A generated walk at speed_m_s: the step from step_for_speed unless given, the hip
    height from hip_height_for unless the geometry passed sets one explicitly."""
    src = "gaits.generator"
    v = float(speed_m_s)
    if not (math.isfinite(v) and 0 < v <= 3.0):
        raise InputError("--speed", speed_m_s, "(0, 3] m/s (a walk)", source=src)
    g = geometry or LegGeometry()
    leg = g.thigh_m + g.shank_m
    step = step_for_speed(v, leg) if step_length_m is None else float(step_length_m)
    if not (math.isfinite(step) and 0.05 <= step <= 1.0):
        raise InputError("--step-length", step_length_m, "[0.05, 1.0] m", source=src)
    if geometry is None:
        hip = hip_height_for(step, g)
        if not math.isfinite(hip):
            raise InputError("--step-length", step, f"a step the {leg:.2f} m leg can reach", source=src)
        from dataclasses import replace
        g = replace(g, hip_height_m=hip)
    return generate(v, step, g, name=name)


def preset(name: str, geometry: LegGeometry | None = None) -> GaitCycle:
    """One of PRESETS (see for_speed for the step and the posture)."""
    if name not in PRESETS:
        raise InputError("gait", name, ", ".join(sorted(PRESETS)), source="gaits.generator")
    return for_speed(PRESETS[name]["speed_m_s"], None, geometry, name=name)
