"""Checks every gait passes before it is played, whatever file it came from.

- period: PERIOD_RANGE_S. A gait cycle of a legged robot or a person lasts 0.25-5 s
  (human walking 0.9-1.4 s, the presets 0.9-1.4 s); 1 ms or 1000 s means the times are
  not in seconds (ms, or samples).
- speed, when the gait states one: SPEED_MAX_M_S (3 m/s is past the walk-run transition
  of a person; the robot falls above ~1 m/s).
- angles: within each joint's range in the model, widened by JOINT_RANGE_MARGIN_RAD on
  each side. The limits are the model's soft stops: a PD target may press a little past
  one (the shipped OpenSim trial's knee reaches -0.097 rad, hyperextended, at heel strike
  against the range's 0), but a target far outside means wrong units or offsets, which
  MuJoCo would only report later as an unstable simulation.
"""
from __future__ import annotations

import math

import numpy as np

from mckibben_biped.actuators.errors import InputError
from .reference import JOINTS

PERIOD_RANGE_S = (0.25, 5.0)
SPEED_MAX_M_S = 3.0
JOINT_RANGE_MARGIN_RAD = 0.15


def check_cycle(cycle, src: str):
    """Period and speed within the documented bounds; returns the cycle."""
    lo, hi = PERIOD_RANGE_S
    if not (lo <= cycle.period_s <= hi):
        raise InputError("period", f"{cycle.period_s:.6g} s", f"[{lo:g}, {hi:g}] s (one gait cycle)", source=src,
                         hint="are the times in seconds?")
    v = cycle.speed_m_s
    if not math.isnan(v) and not (0.0 < v <= SPEED_MAX_M_S):
        raise InputError("speed_m_s", v, f"(0, {SPEED_MAX_M_S:g}] m/s", source=src)
    return cycle


def check_joint_ranges(cycle, joint_range, model_src: str | None = None,
                       margin: float = JOINT_RANGE_MARGIN_RAD):
    """Every reference angle within its joint's range (+- margin); names the joint and the range."""
    rng = np.asarray(joint_range, dtype=float)
    q = np.asarray(cycle.q_rad, dtype=float)
    for j, jn in enumerate(JOINTS):
        lo, hi = rng[j]
        bad = (q[:, j] < lo - margin) | (q[:, j] > hi + margin)
        if bad.any():
            i = int(np.argmax(bad))
            model = f" of the model {model_src}" if model_src else ""
            raise InputError(jn, f"{q[i, j]:.4g} rad at phase {cycle.phase[i]:.3f}",
                             f"[{lo - margin:.3g}, {hi + margin:.3g}] rad: the joint's range [{lo:g}, {hi:g}] rad"
                             f"{model} +- {margin:g}", source=cycle.source,
                             hint="angles in rad, robot signs (gaits.reference); degrees or an offset?")
