"""One tester test of a fiber: its columns, its kind, its rates and which samples a fit reads.

Isobaric tests hold the pressure and sweep the contraction; isometric tests hold the
contraction and sweep the pressure; the kind is read from the data (`classify`). The strain
rate is a cubic Savitzky-Golay derivative over DERIV_WINDOW_S: the tests are quasi-static, and
the window is short next to a sweep.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

DERIV_WINDOW_S = 0.2   # Savitzky-Golay window of deps/dt (quasi-static tests)
HOLD_RATE_FRAC = 0.05  # |deps/dt| below this fraction of the test's peak rate: held, not moving


@dataclass
class Test:
    """One test's columns (SI) and what the fit derives from them."""

    name: str
    time_s: np.ndarray
    contraction_m: np.ndarray
    force_N: np.ndarray
    pressure_Pa: np.ndarray
    active_fibers: np.ndarray
    flow_m3_s: np.ndarray | None = None
    kind: str = ""                  # isobaric | isometric | mixed (from the data)
    eps: np.ndarray = field(default=None, repr=False)
    eps_dot: np.ndarray = field(default=None, repr=False)
    direction: np.ndarray = field(default=None, repr=False)   # +1 shortening, -1 lengthening, 0 held
    v_short: np.ndarray = field(default=None, repr=False)     # shortening speed, m/s
    window: int = 5


def classify(t: Test, l0_m: float) -> str:
    """Isobaric: pressure spread (5-95 %) under 5 % of its median while the contraction moves
    by more than 1 % of l0. Isometric: contraction spread under 0.5 % of l0 while pressure
    moves by more than 20 % of its largest value. Anything else: mixed (still fitted)."""
    p5, p50, p95 = np.percentile(t.pressure_Pa, [5, 50, 95])
    x5, x95 = np.percentile(t.contraction_m, [5, 95])
    if p50 > 0 and (p95 - p5) < 0.05 * p50 and (x95 - x5) > 0.01 * l0_m:
        return "isobaric"
    if (x95 - x5) < 0.005 * l0_m and (p95 - p5) > 0.2 * max(float(np.max(t.pressure_Pa)), 1e-300):
        return "isometric"
    return "mixed"


def prepare(t: Test, l0_m: float) -> Test:
    dt = float(np.median(np.diff(t.time_s)))
    odd_max = t.time_s.size if t.time_s.size % 2 else t.time_s.size - 1
    w = min(max(5, int(round(DERIV_WINDOW_S / dt)) | 1), odd_max)
    t.window = w
    t.eps = t.contraction_m / l0_m
    t.eps_dot = savgol_filter(t.eps, w, 3, deriv=1, delta=dt) if w >= 5 else np.gradient(t.eps, t.time_s)
    peak = float(np.max(np.abs(t.eps_dot)))
    moving = np.abs(t.eps_dot) > HOLD_RATE_FRAC * peak
    t.direction = np.where(moving, np.sign(t.eps_dot), 0.0)
    t.kind = classify(t, l0_m)
    if t.kind == "isometric":
        t.direction[:] = 0.0   # held: the rate is sensor noise
    t.v_short = t.eps_dot * l0_m
    return t


def force_samples(t: Test) -> np.ndarray:
    """Which samples of a test the force fit uses, and how it reads them (held or moving).

    Isometric tests: every sample, read as held (on the contraction branch: a fiber held while
    its pressure rises tends to shorten, and its static friction opposes that; the paper reads
    its blocked-force tests so). Other tests: the samples whose whole derivative window moves
    one way; near a reversal the smoothed speed is not good enough for a rate-dependent law."""
    if t.kind == "isometric":
        return np.ones(t.time_s.size, dtype=bool)
    w = t.window
    h = w // 2
    d = t.direction
    ok = np.zeros(d.size, dtype=bool)
    for i in range(h, d.size - h):
        ok[i] = d[i] != 0 and d[i - h] == d[i] and d[i + h] == d[i]
    # windows are short next to the test's length: checking the ends and the centre suffices,
    # since a reversal inside the window changes the sign at one end
    return ok


def steady_samples(t: Test) -> np.ndarray:
    """Every w-th sample whose whole derivative window moves one way: near a reversal the
    smoothed deps/dt rounds the corner, which would bias r0 and alpha0 through the flow."""
    w = t.window
    d = t.direction
    h = w // 2
    keep = []
    for i in range(h, d.size - h, w):
        seg = d[i - h:i + h + 1]
        if seg[0] != 0 and np.all(seg == seg[0]):
            keep.append(i)
    return np.asarray(keep, dtype=int)
