"""One periodic gait cycle and how to play it back.

A `GaitCycle` is what every gait source (the embedded generator, an OpenSim
trial, a CSV file) turns into, so the rest of the project sees one type.

Conventions (robot, all angles in rad):
- joint order is `JOINTS`;
- hip   > 0 = flexion, thigh swung forward (relative to an upright trunk);
- knee  > 0 = flexion, knee bent (OpenSim's knee_angle has the opposite sign);
- ankle > 0 = dorsiflexion, toes towards the shin.
- phase runs over [0, 1) and phase 0 is a right heel strike; time t = 0 is
  phase 0, and phase 1 is the same instant as phase 0 of the next cycle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from mckibben_biped.actuators.errors import InputError

JOINTS = ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l")

# Playback-rate limits: outside this range a cycle recorded at one cadence is
# no longer a plausible gait for the same legs (and 0 would divide by zero).
SPEED_SCALE_MIN = 0.25  # exclusive
SPEED_SCALE_MAX = 4.0   # inclusive


def _check_speed_scale(speed_scale, source):
    s = float(speed_scale)
    if not (SPEED_SCALE_MIN < s <= SPEED_SCALE_MAX):  # also rejects NaN
        raise InputError("speed_scale", speed_scale,
                         f"({SPEED_SCALE_MIN}, {SPEED_SCALE_MAX}]", source=source)
    return s


@dataclass(frozen=True)
class GaitCycle:
    """One periodic cycle of the six joint angles.

    Attributes:
        name: short label ("walk", "opensim", a file stem...).
        source: where it came from (a path or a description), for run.json.
        period_s: cycle duration at speed_scale = 1.
        speed_m_s: forward speed the gait is meant to produce; NaN if unknown.
        step_length_m: half a stride; NaN if unknown.
        phase: (K,) strictly increasing values in [0, 1), phase[0] == 0.
        q_rad: (K, 6) joint angles at those phases, columns in JOINTS order.
        right_stance: (K,) bool, True where the right foot is on the ground.
        meta: free-form extra facts (geometry used, detected events...); not
            compared by ==.
    """

    name: str
    source: str
    period_s: float
    speed_m_s: float
    step_length_m: float
    phase: np.ndarray
    q_rad: np.ndarray
    right_stance: np.ndarray
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        src = self.source or None
        period = float(self.period_s)
        if not (math.isfinite(period) and period > 0):
            raise InputError("period_s", self.period_s, "a finite duration > 0 s", source=src)
        phase = np.array(self.phase, dtype=float).reshape(-1)
        q = np.array(self.q_rad, dtype=float)
        stance = np.array(self.right_stance, dtype=bool).reshape(-1)
        k = phase.size
        if k < 4:
            raise InputError("phase", k, "at least 4 samples per cycle", source=src)
        if q.shape != (k, len(JOINTS)):
            raise InputError("q_rad", q.shape, f"shape ({k}, {len(JOINTS)})", source=src)
        if stance.shape != (k,):
            raise InputError("right_stance", stance.shape, f"shape ({k},)", source=src)
        if not (np.all(np.isfinite(phase)) and phase[0] == 0.0 and phase[-1] < 1.0
                and np.all(np.diff(phase) > 0)):
            raise InputError("phase", phase[[0, -1]].tolist(),
                             "strictly increasing values in [0, 1) starting at 0", source=src)
        if not np.all(np.isfinite(q)):
            raise InputError("q_rad", "non-finite value", "finite angles in rad", source=src)
        # Store read-only copies so a frozen cycle really cannot change under
        # the spline built from it.
        for name, arr in (("phase", phase), ("q_rad", q), ("right_stance", stance)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "period_s", period)
        object.__setattr__(self, "speed_m_s", float(self.speed_m_s))
        object.__setattr__(self, "step_length_m", float(self.step_length_m))
        # Periodic spline over phase: close the loop by repeating sample 0 at
        # phase 1, so position, velocity and acceleration are continuous
        # across the wrap (no kink at the heel strike).
        ph = np.append(phase, 1.0)
        qq = np.vstack([q, q[:1]])
        object.__setattr__(self, "_spline", CubicSpline(ph, qq, axis=0, bc_type="periodic"))

    def __eq__(self, other):
        if not isinstance(other, GaitCycle):
            return NotImplemented
        return (self.name == other.name and self.source == other.source
                and self.period_s == other.period_s
                and np.array_equal(self.phase, other.phase)
                and np.array_equal(self.q_rad, other.q_rad)
                and np.array_equal(self.right_stance, other.right_stance)
                and _same_float(self.speed_m_s, other.speed_m_s)
                and _same_float(self.step_length_m, other.step_length_m))

    __hash__ = None  # holds arrays: not hashable

    def _where(self):
        """What to name in an error: the file if the cycle came from one."""
        if self.source.lower().endswith((".csv", ".mot", ".sto")):
            return self.source
        return f"gait {self.name!r}"

    def sample(self, t_s, speed_scale: float = 1.0):
        """Joint angles, rates and accelerations at times t_s.

        speed_scale > 1 plays the cycle faster: the phase advances
        speed_scale / period_s per second, so qd scales by speed_scale and qdd
        by speed_scale**2 (the path in joint space is unchanged).

        Returns (q, qd, qdd) in rad, rad/s, rad/s^2, each (n, 6) for an array
        of times or (6,) for a scalar time.
        """
        s = _check_speed_scale(speed_scale, self._where())
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            raise InputError("t_s", "non-finite time", "finite times in s", source=self._where())
        rate = s / self.period_s  # phase per second
        ph = np.mod(t * rate, 1.0)
        sp = self._spline
        q = sp(ph)
        qd = sp(ph, 1) * rate
        qdd = sp(ph, 2) * rate**2
        return q, qd, qdd

    def table(self, n: int, speed_scale: float = 1.0) -> dict:
        """Dense, uniformly sampled copy of one cycle for compiled playback.

        Sample i is at phase i/n (the endpoint phase 1 is left out: index n
        wraps to index 0), time i * dt_s. Playback code can interpolate these
        linearly or with its own cubic and wrap indices modulo n.

        Returns a dict: phase (n,), t_s (n,), q, qd, qdd (n, 6), right_stance
        (n,), period_s and dt_s (scaled), speed_m_s (scaled), joints.
        """
        s = _check_speed_scale(speed_scale, self._where())
        if isinstance(n, bool) or int(n) != n or n < 4:
            raise InputError("n", n, "an integer >= 4", source=self._where())
        n = int(n)
        period = self.period_s / s
        phase = np.arange(n) / n
        t = phase * period
        q, qd, qdd = self.sample(t, speed_scale=s)
        # Stance flags: take the flag of the stored sample at or before each
        # phase (flags are piecewise constant, interpolating them is meaningless).
        idx = np.searchsorted(self.phase, phase, side="right") - 1
        return {
            "joints": JOINTS,
            "phase": phase,
            "t_s": t,
            "q": q,
            "qd": qd,
            "qdd": qdd,
            "right_stance": self.right_stance[idx].copy(),
            "period_s": period,
            "dt_s": period / n,
            "speed_m_s": self.speed_m_s * s,
        }

    def duty_factor(self) -> float:
        """Fraction of the cycle the right foot is on the ground."""
        w = np.diff(np.append(self.phase, 1.0))
        return float(np.sum(w[self.right_stance]))


def _same_float(a, b):
    return (a == b) or (math.isnan(a) and math.isnan(b))
