"""WHERE is the gap: noise floor, regime and frequency localisation, effect signatures.

Noise floor: the residual's spectrum above a quarter of the sampling rate holds no model
misfit at these stroke rates, only white sensor noise (the measured channel's and what
the inputs' noise carries through the nominal model). Its level, estimated robustly
(median periodogram / ln 2, exact for white Gaussian noise), is the floor sigma.
A gap is significant when the residual energy below LF_CUTOFF_HZ exceeds what white
noise at the floor would put there by LF_RATIO_MIN (the test is one-sided and has ~1000
degrees of freedom on a nine-trial set, so 1.5 is many standard deviations away).
"""
from __future__ import annotations

import numpy as np

from . import nominal_model as M

LF_CUTOFF_HZ = 25.0
LF_RATIO_MIN = 1.5
FREQ_BANDS_HZ = (0.0, 1.0, 3.0, 10.0, 25.0)


def _psd(r, fs):
    n = r.size
    R = np.fft.rfft(r)
    p = (R.real ** 2 + R.imag ** 2) / n          # E[p] = sigma^2 for white noise
    f = np.fft.rfftfreq(n, 1.0 / fs)
    w = np.full(p.size, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    return f, p, w                               # sum(w p) = sum(r^2)


def _hf_white(r, fs):
    """White-noise variance from the Hann-windowed periodogram above fs/4 (median / ln 2): the
    window keeps the leakage of large low-frequency content out of the high band."""
    x = r - np.mean(r)
    w = np.hanning(x.size)
    R = np.fft.rfft(x * w)
    p = (R.real ** 2 + R.imag ** 2) / float(np.sum(w * w))
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    return f, p


def _segments(inp: M.Inputs, r: np.ndarray, signal: str):
    m = inp.mask(signal)
    for s in inp.segs:
        mm = m[s]
        if mm.sum() >= 32 and mm.all():
            dt = float(np.median(inp.dt[s][1:]))
            yield s, r[s], 1.0 / dt


def noise_sources(inp: M.Inputs, signal: str) -> list:
    """Input-noise paths into the nominal prediction of `signal`: (sensitivity, input sigma, filter).

    force: pressure and strain noise, through the input smoother, times dF/dP and dF/deps;
    flow: strain noise through the strain-rate filter, times n dV/deps; pressure: none (the
    command is noise-free)."""
    r = inp.rig
    fc = lambda dt, n: M.filter_coeffs(dt, n, "smooth")  # noqa: E731
    sig_e = channel_noise(inp, inp.eps_raw, signal) if inp.eps_raw is not None else 0.0
    if signal == "force":
        dp = 1e-4 * r.supply_Pa
        de = 1e-5
        fv = lambda p, e: M.force_vec(p, e, inp.n, r.r0_m, r.alpha0, r.fcoef, r.ecoef)  # noqa: E731
        s_p = (fv(inp.p + dp, inp.eps) - fv(inp.p - dp, inp.eps)) / (2 * dp)
        s_e = (fv(inp.p, inp.eps + de) - fv(inp.p, inp.eps - de)) / (2 * de)
        sig_p = channel_noise(inp, inp.meas["pressure"], signal)
        return [(s_p, sig_p, fc), (s_e, sig_e, fc)]
    if signal == "flow":
        s = inp.n * M.dvde_vec(inp.eps, r.r0_m, r.l0_m, r.alpha0)
        return [(s, sig_e, lambda dt, n: M.filter_coeffs(dt, n, "rate"))]
    return []


def noise_floor(inp: M.Inputs, r: np.ndarray, signal: str, sources=()) -> dict:
    """Noise floor of residual r: its white sensor part (median periodogram above fs/4, less what
    the input-noise paths put there) plus the input noise carried through the model, with the
    spectrum each path has. sigma = RMS residual a perfect model would leave. lf_ratio = observed
    residual energy below LF_CUTOFF_HZ over the energy that floor puts there."""
    n_tot = 0
    w_acc = f_acc = lf_obs = lf_exp = 0.0
    dsig = []
    for s, rr, fs in _segments(inp, r, signal):
        f, p, w = _psd(rr, fs)
        prop = np.zeros(f.size)
        for sens, sig_in, cfn in sources:
            if not sig_in or not np.isfinite(sig_in):
                continue
            h = np.fft.rfft(cfn(1.0 / fs, rr.size), n=rr.size)
            prop += float(np.mean(sens[s] ** 2)) * sig_in ** 2 * np.abs(h) ** 2
        fw, pw = _hf_white(rr, fs)
        hf = fw >= fs / 4.0
        s_w2 = max(float(np.median(pw[hf])) / np.log(2.0) - float(np.median(prop[hf])), 0.0)
        n = rr.size
        w_acc += s_w2 * n
        f_acc += s_w2 * n + float(np.sum(w * prop))
        lf = f <= min(LF_CUTOFF_HZ, fs / 10.0)
        lf_obs += float(np.sum(w[lf] * p[lf]))
        lf_exp += float(np.sum(w[lf] * (s_w2 + prop[lf])))
        n_tot += n
        d2 = np.diff(rr, 2)
        dsig.append(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))
    if n_tot == 0:
        return {"sigma": float("nan"), "sigma_sensor": float("nan"), "lf_ratio": float("nan"),
                "sigma_differencing": float("nan"), "method": ""}
    return {"sigma": float(np.sqrt(f_acc / n_tot)),
            "sigma_sensor": float(np.sqrt(w_acc / n_tot)),
            "sigma_differencing": float(np.median(dsig)),
            "lf_ratio": float(lf_obs / lf_exp) if lf_exp > 0 else float("inf"),
            "method": "white level of the nominal residual above fs/4, plus input noise propagated "
                      "through the model's input filters"}


def channel_noise(inp: M.Inputs, x: np.ndarray, signal: str) -> float:
    vals = []
    for _, xx, fs in _segments(inp, x, signal):
        f, p = _hf_white(xx, fs)
        vals.append(float(np.median(p[f >= fs / 4.0])) / np.log(2.0))
    return float(np.sqrt(np.mean(vals))) if vals else float("nan")


def _bins(r, keys, labels, sigma):
    e = r * r
    tot = float(e.sum()) or 1.0
    exc = [max(float(e[k].sum()) - sigma ** 2 * int(k.sum()), 0.0) for k in keys]
    etot = sum(exc) or 1.0
    out = []
    for k, lab, x in zip(keys, labels, exc):
        cnt = int(k.sum())
        out.append({"label": lab, "samples": cnt, "sample_share": cnt / max(r.size, 1),
                    "energy_share": float(e[k].sum()) / tot, "excess_share": x / etot,
                    "rms": float(np.sqrt(e[k].mean())) if cnt else None})
    return out


def regimes(inp: M.Inputs, r: np.ndarray, signal: str, sigma: float, exc: dict | None = None) -> dict:
    """Share of the residual per operating bin. Bins the data do not populate are left out: no
    direction or speed bins when the strain does not move above its noise (exc, from
    excitation.py), no strain bands when it spans no more than its noise, no pressure-direction
    bins when the pressure does not move; empty bins are dropped, never filled from round-off."""
    m = inp.mask(signal)
    rr = r[m]
    pr = inp.p[m] / inp.rig.supply_Pa
    eps = inp.eps[m]
    ed = inp.epsdot[m]
    pd = inp.pdot[m]
    st = exc["strain"] if exc else {"moves": True, "spans": True, "rate_threshold": 0.0}
    pe = exc["pressure"] if exc else {"moves": True, "rate_threshold": 0.0}
    out = {}
    omitted = []

    def keep(keys, labels):
        kl = [(k, lab) for k, lab in zip(keys, labels) if int(k.sum()) > 0]
        return [k for k, _ in kl], [lab for _, lab in kl]

    edges = (0.0, 1 / 3, 2 / 3)
    keys = [(pr >= lo) & (pr < hi) for lo, hi in zip(edges, edges[1:] + (np.inf,))]
    keys[0] |= pr < 0
    out["pressure_band"] = _bins(rr, *keep(keys, ["P < 0.33 Ps", "0.33-0.67 Ps", "P > 0.67 Ps"]), sigma)
    if st["spans"] and eps.size:
        q = np.quantile(eps, [0, 0.25, 0.5, 0.75, 1.0])
        keys = [(eps >= q[i]) & ((eps < q[i + 1]) if i < 3 else (eps <= q[4])) for i in range(4)]
        out["strain_band"] = _bins(rr, *keep(keys, [f"eps {q[i]:.3f}-{q[i + 1]:.3f}" for i in range(4)]), sigma)
    else:
        omitted.append("strain_band: the strain spans no more than its noise")
    if st["moves"] and ed.size:
        keys, thr = _direction(ed, st["rate_threshold"])
        out["direction"] = _bins(rr, *keep(keys, ["shortening", "lengthening", "holding"]), sigma)
        mv = np.abs(ed) > thr
        q = np.quantile(np.abs(ed[mv]), [1 / 3, 2 / 3])
        keys = [mv & (np.abs(ed) < q[0]), mv & (np.abs(ed) >= q[0]) & (np.abs(ed) < q[1]), mv & (np.abs(ed) >= q[1])]
        out["speed"] = _bins(rr, *keep(keys, [f"moving, |deps/dt| < {q[0]:.3g}/s", f"{q[0]:.3g}-{q[1]:.3g}/s",
                                              f"> {q[1]:.3g}/s"]), sigma)
    else:
        omitted.append("direction, speed: the strain does not move above its noise")
    if pe["moves"] and pd.size:
        keys, _ = _direction(pd, pe["rate_threshold"])
        out["pressure_direction"] = _bins(rr, *keep(keys, ["pressurising", "depressurising", "steady"]), sigma)
    else:
        omitted.append("pressure_direction: the pressure does not move above its noise")
    out["omitted"] = omitted
    return out


def _direction(rate: np.ndarray, noise_threshold: float):
    """Samples rising, falling and holding: a rate counts as motion above 5 % of its largest
    value and above its noise. Returns the three masks and the threshold used."""
    thr = max(0.05 * float(np.max(np.abs(rate))), noise_threshold)
    return [rate > thr, rate < -thr, np.abs(rate) <= thr], thr


def hysteresis(inp: M.Inputs, r: np.ndarray, exc: dict | None = None) -> list:
    """Loop width per pressure band: mean residual lengthening minus shortening (N), and per unit
    active pressure-area n P pi r0^2 (constant across bands for pressure-proportional friction).
    Empty when the strain does not move (no loop in strain can exist)."""
    ed = inp.epsdot
    if exc and not exc["strain"]["moves"]:
        return []
    thr = max(0.1 * float(np.max(np.abs(ed))), exc["strain"]["rate_threshold"] if exc else 0.0)
    pr = inp.p / inp.rig.supply_Pa
    edges = (0.0, 1 / 3, 2 / 3, np.inf)
    out = []
    for lo, hi, lab in zip(edges, edges[1:], ["P < 0.33 Ps", "0.33-0.67 Ps", "P > 0.67 Ps"]):
        b = (pr >= lo) & (pr < hi)
        up, dn = b & (ed > thr), b & (ed < -thr)
        if up.sum() < 20 or dn.sum() < 20:
            out.append({"label": lab, "width_N": None, "width_per_PA": None})
            continue
        w = float(r[dn].mean() - r[up].mean())
        pa = float(np.mean((inp.n * np.maximum(inp.p, 0) * inp.rig.area_m2)[b & (np.abs(ed) > thr)]))
        out.append({"label": lab, "width_N": w, "width_per_PA": w / pa if pa > 0 else None,
                    "mean_pressure_Pa": float(inp.p[b].mean())})
    return out


def _coherence(r, xs, fs, nper):
    """Magnitude-squared coherence of r with each x (Welch, Hann, 50 % overlap, mean removed)."""
    step = max(nper // 2, 1)
    starts = range(0, r.size - nper + 1, step)
    win = np.hanning(nper)

    def segs(x):
        a = np.stack([x[i:i + nper] for i in starts])
        a = (a - a.mean(axis=1, keepdims=True)) * win
        return np.fft.rfft(a, axis=1)

    R = segs(r)
    prr = np.mean(np.abs(R) ** 2, axis=0)
    out = []
    for x in xs:
        X = segs(x)
        pxx = np.mean(np.abs(X) ** 2, axis=0)
        prx = np.mean(R * np.conj(X), axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            out.append(np.nan_to_num(np.abs(prx) ** 2 / (prr * pxx)))
    return np.fft.rfftfreq(nper, 1.0 / fs), out


def frequency(inp: M.Inputs, r: np.ndarray, signal: str, sigma: float, exc: dict | None = None) -> dict:
    edges = list(FREQ_BANDS_HZ)
    energy, expected = np.zeros(len(edges)), np.zeros(len(edges))
    coh = {}
    regs = {"strain": inp.eps, "strain_rate": inp.epsdot, "pressure": inp.p, "pressure_rate": inp.pdot}
    if exc:   # coherence with an input that never moves is coherence with its noise: left out
        if not exc["strain"]["moves"]:
            regs.pop("strain_rate")
            if not exc["strain"]["spans"]:
                regs.pop("strain")
        if not exc["pressure"]["moves"]:
            regs.pop("pressure_rate")
    for s, rr, fs in _segments(inp, r, signal):
        f, p, w = _psd(rr, fs)
        idx = np.searchsorted(edges, f, side="right") - 1
        for b in range(len(edges)):
            k = idx == b
            energy[b] += float(np.sum(w[k] * p[k]))
            expected[b] += sigma ** 2 * float(np.sum(w[k]))
        ff, cs = _coherence(rr, [x[s] for x in regs.values()], fs, min(256, rr.size))
        lf = (ff > 0) & (ff <= LF_CUTOFF_HZ)
        for name, c in zip(regs, cs):
            coh.setdefault(name, []).append(float(np.mean(c[lf])) if lf.any() else 0.0)
    tot = float(energy.sum()) or 1.0
    exc = np.maximum(energy - expected, 0.0)
    etot = float(exc.sum()) or 1.0
    labels = [f"{edges[i]:g}-{edges[i + 1]:g} Hz" for i in range(len(edges) - 1)] + [f"> {edges[-1]:g} Hz"]
    bands = [{"label": lab, "energy_share": float(energy[i]) / tot, "excess_share": float(exc[i]) / etot,
              "noise_share": float(expected[i]) / tot} for i, lab in enumerate(labels)]
    return {"bands": bands, "coherence_lf": {k: float(np.mean(v)) for k, v in coh.items()}}


# Signature regressor of each effect and the sign its residual correlation must have.
def _signature_regressor(effect_id, inp: M.Inputs, nominal_pred: dict):
    if effect_id == "braid_friction":
        thr = 0.05 * float(np.max(np.abs(inp.epsdot)))
        return inp.n * np.maximum(inp.p, 0) * np.sign(inp.epsdot) * (np.abs(inp.epsdot) > thr), -1, \
            "n P sign(deps/dt)"
    if effect_id == "viscous_damping":
        return inp.n * inp.epsdot, -1, "n deps/dt"
    if effect_id == "bladder_elasticity":
        return inp.n * inp.eps, -1, "n eps"
    if effect_id == "sensor_delay":
        fd = np.empty(inp.size)
        for s in inp.segs:
            fd[s] = np.gradient(nominal_pred["force"][s], inp.t[s])
        return fd, -1, "dF_nominal/dt"
    if effect_id == "fluid_compressibility":
        r = inp.rig
        return inp.n * M.volume_vec(inp.eps, r.r0_m, r.l0_m, r.alpha0) * inp.pdot, +1, "n V dP/dt"
    if effect_id == "valve_dynamics":
        pc = np.where(np.isfinite(inp.pcmd), inp.pcmd, 0.0)
        d = np.empty(inp.size)
        for s in inp.segs:
            d[s] = np.gradient(pc[s], inp.t[s])
        return d, -1, "dP_command/dt"
    return None, 0, ""


def signature(effect_id, signal, inp: M.Inputs, r: np.ndarray, nominal_pred: dict) -> dict:
    x, sign, name = _signature_regressor(effect_id, inp, nominal_pred)
    if x is None:
        return {}
    m = inp.mask(signal) & np.isfinite(x)
    if m.sum() < 10 or np.std(x[m]) == 0 or np.std(r[m]) == 0:
        return {"regressor": name, "corr": 0.0, "share_explained": 0.0, "sign_ok": False}
    c = float(np.corrcoef(x[m], r[m])[0, 1])
    return {"regressor": name, "corr": c, "share_explained": c * c, "sign_ok": bool(np.sign(c) == sign)}
