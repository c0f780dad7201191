"""What a trial set can test: strain and pressure motion, their frequency content, the channels.

A candidate acts through some input (braid friction and damping through the strain rate,
compressibility through dP/dt into the flow channel, the valve through command changes). If
the data never move that input above its own noise, the fit of the candidate is a fit to
noise: its parameters are unidentifiable and any "signature" is round-off. Such candidates
are listed in `untestable` with the reason, and are neither fitted nor ranked.

Motion thresholds are set from the data's own noise, not from the signal's maximum: the
strain-rate noise is the strain channel's white level through the strain-rate filter, and a
sample "moves" when |deps/dt| exceeds MOTION_SIGMAS times that (a 5-sigma excursion of white
noise happens once in ~2 million samples). An input is excited when at least MOVING_FRACTION
of the samples move and its 1-99 % range spans at least RANGE_SIGMAS noise sigmas.
"""
from __future__ import annotations

import numpy as np

from . import nominal_model as M
from . import gap_location as W

MOTION_SIGMAS = 5.0
MOVING_FRACTION = 0.05
RANGE_SIGMAS = 20.0
HIGH_BAND_HZ = 3.0          # content above this (fraction of the input's variance) is reported

# Which input each candidate needs (besides its signal's channel).
NEEDS = {"braid_friction": ("strain_motion",), "viscous_damping": ("strain_motion",),
         "bladder_elasticity": ("strain_range",), "sensor_delay": ("force_change",),
         "fluid_compressibility": ("pressure_motion",), "valve_dynamics": ("command_motion",)}
REASONS = {"strain_motion": "the strain does not move (deps/dt stays within {thr:.3g} /s, {k:g} sigma of its "
                            "noise, on {frac:.1%} of samples < {need:.0%}): a velocity-driven effect cannot act",
           "strain_range": "the strain spans only {rng:.3g} (< {k:g} noise sigmas): a strain-dependent effect "
                           "cannot be told from a gain",
           "force_change": "neither strain nor pressure moves: the force never changes, so a delay cannot show",
           "pressure_motion": "the pressure does not move (dP/dt above noise on {frac:.1%} of samples): "
                              "compressibility flow cannot show",
           "command_motion": "the pressure command does not move: valve dynamics cannot show"}


def _rate_noise(inp: M.Inputs, x_raw, kind_seconds, signal="force") -> float:
    """White level of x_raw (per sample) through a cubic Savitzky-Golay derivative filter."""
    sig = W.channel_noise(inp, x_raw, signal)
    if not np.isfinite(sig):
        return 0.0
    dt = float(np.median(inp.dt[1:])) if inp.size > 1 else 1.0
    n = int(min(s_.stop - s_.start for s_ in inp.segs))
    w = M._window(dt, kind_seconds, n)
    from scipy.signal import savgol_coeffs
    h = savgol_coeffs(w, 3, deriv=1, delta=dt) if w >= 5 else np.array([1.0, -1.0]) / dt
    return float(sig * np.sqrt(np.sum(h * h)))


def _motion(x, xdot, sig_x, sig_xd):
    thr = max(MOTION_SIGMAS * sig_xd, 1e-300)
    frac = float(np.mean(np.abs(xdot) > thr)) if xdot.size else 0.0
    rng = float(np.percentile(x, 99) - np.percentile(x, 1)) if x.size else 0.0
    return {"rate_threshold": thr, "moving_fraction": frac, "range": rng, "noise_sigma": sig_x,
            "rate_noise_sigma": sig_xd,
            "moves": bool(frac >= MOVING_FRACTION and rng >= RANGE_SIGMAS * max(sig_x, 1e-300)),
            "spans": bool(rng >= RANGE_SIGMAS * max(sig_x, 1e-300))}


def _high_share(inp: M.Inputs, x):
    """Share of x's (mean-removed, per trial) variance above HIGH_BAND_HZ."""
    hi = tot = 0.0
    for s in inp.segs:
        xx = x[s] - np.mean(x[s])
        if xx.size < 8:
            continue
        f = np.fft.rfftfreq(xx.size, float(np.median(inp.dt[s][1:])))
        p = np.abs(np.fft.rfft(xx)) ** 2
        hi += float(p[f > HIGH_BAND_HZ].sum())
        tot += float(p[1:].sum())
    return hi / tot if tot > 0 else 0.0


def excitation(inp: M.Inputs) -> dict:
    """Motion, range and frequency content of the inputs, and which channels are present."""
    sig_e = W.channel_noise(inp, inp.eps_raw, "force")
    sig_ed = _rate_noise(inp, inp.eps_raw, M.STRAIN_RATE_WINDOW_S)
    sig_p = W.channel_noise(inp, inp.meas["pressure"], "force")
    sig_pd = _rate_noise(inp, inp.meas["pressure"], M.PRESSURE_RATE_WINDOW_S)
    strain = _motion(inp.eps, inp.epsdot, sig_e, sig_ed)
    pressure = _motion(inp.p, inp.pdot, sig_p, sig_pd)
    strain["above_3Hz_share"] = _high_share(inp, inp.eps)
    pressure["above_3Hz_share"] = _high_share(inp, inp.p)
    pc = inp.pcmd
    has_cmd = bool(np.isfinite(pc).sum() >= 32)
    cmd_moves = False
    if has_cmd:
        pcf = pc[np.isfinite(pc)]
        cmd_moves = bool(np.percentile(pcf, 99) - np.percentile(pcf, 1) >= RANGE_SIGMAS * max(sig_p, 1e-300))
    return {"strain": strain, "pressure": pressure,
            "channels": {"flow": bool(np.isfinite(inp.meas["flow"]).sum() >= 32), "pressure_command": has_cmd},
            "command_moves": cmd_moves,
            "thresholds": {"motion_sigmas": MOTION_SIGMAS, "moving_fraction": MOVING_FRACTION,
                           "range_sigmas": RANGE_SIGMAS}}


def untestable(exc: dict, effect_ids) -> list:
    """[{"effect", "reason"}] for the candidates the data cannot test (not fitted, not ranked)."""
    st, pr = exc["strain"], exc["pressure"]
    ok = {"strain_motion": st["moves"], "strain_range": st["spans"],
          "force_change": st["moves"] or pr["moves"], "pressure_motion": pr["moves"],
          "command_motion": exc["command_moves"]}
    fmt = {"strain_motion": dict(thr=st["rate_threshold"], k=MOTION_SIGMAS, frac=st["moving_fraction"],
                                 need=MOVING_FRACTION),
           "strain_range": dict(rng=st["range"], k=RANGE_SIGMAS),
           "force_change": {}, "pressure_motion": dict(frac=pr["moving_fraction"]), "command_motion": {}}
    out = []
    for eid in effect_ids:
        for need in NEEDS.get(eid, ()):
            if not ok[need]:
                out.append({"effect": eid, "reason": REASONS[need].format(**fmt[need])})
                break
    return out
