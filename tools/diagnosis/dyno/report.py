"""The diagnosis report: Markdown plus PNGs (matplotlib Agg), every file written atomically."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import fit as F  # noqa: E402
from . import nominal_model as M  # noqa: E402
from mckibben_biped.tools.io.files import save_figure  # noqa: E402
from .trial_set import atomic_write_text  # noqa: E402
from .effects import CALIBRATION_ONLY, REGISTRY  # noqa: E402

BANDS = ((0.0, 1 / 3, "P < 0.33 Ps"), (1 / 3, 2 / 3, "0.33-0.67 Ps"), (2 / 3, np.inf, "P > 0.67 Ps"))


def _save(fig, path: Path):
    save_figure(fig, path, dpi=90, tight=False)   # the project's one atomic writer (tools/fileio)
    return path.name


def _best_for(result, signal):
    """The verdict if it acts on `signal`, else the best-ranked candidate on it."""
    rows = [r for r in result["ranking"] if r["signal"] == signal]
    for r in rows:
        if r["effect"] == result["verdict"]:
            return r
    return rows[0] if rows else None


def _fig_residual_vs_strain(inp, resid, signals, out):
    fig, axes = plt.subplots(len(signals), 3, figsize=(11, 2.8 * len(signals)), squeeze=False, sharex=True)
    pr = inp.p / inp.rig.supply_Pa
    for i, s in enumerate(signals):
        r = resid[s]
        for j, (lo, hi, lab) in enumerate(BANDS):
            ax = axes[i, j]
            b = (pr >= lo) & (pr < hi) & np.isfinite(r)
            up, dn = b & (inp.epsdot > 0), b & (inp.epsdot <= 0)
            ax.plot(inp.eps[up], r[up], ".", ms=1, color="tab:red", label="shortening")
            ax.plot(inp.eps[dn], r[dn], ".", ms=1, color="tab:blue", label="lengthening")
            ax.axhline(0, color="k", lw=0.5)
            ax.set_title(f"{s} residual, {lab}", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"measured - nominal [{M.UNITS[s]}]")
            if i == len(signals) - 1:
                ax.set_xlabel("strain eps")
        axes[i, 0].legend(fontsize=7, markerscale=6)
    fig.tight_layout()
    return _save(fig, out / "residual_vs_strain.png")


def _pick_trials(inp, k=3):
    means = [float(inp.p[s].mean()) for s in inp.segs]
    order = np.argsort(means)
    idx = [order[0], order[len(order) // 2], order[-1]]
    return list(dict.fromkeys(int(i) for i in idx))[:k]


def _fig_hysteresis(inp, resid_before, resid_after, label_after, out):
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    for ti in _pick_trials(inp):
        s = inp.segs[ti]
        lab = f"{inp.names[ti]} (P~{inp.p[s].mean() / inp.rig.supply_Pa:.2f} Ps, n={int(inp.n[s][0])})"
        axes[0].plot(inp.eps[s], resid_before[s], lw=0.6, label=lab)
        axes[1].plot(inp.eps[s], resid_after[s], lw=0.6)
    axes[0].set_title("force residual loops, nominal", fontsize=9)
    axes[1].set_title(f"after {label_after}", fontsize=9)
    for ax in axes:
        ax.set_xlabel("strain eps")
        ax.axhline(0, color="k", lw=0.5)
    axes[0].set_ylabel("measured - model [N]")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out / "hysteresis.png")


def _welch(r, fs, nper=512):
    nper = min(nper, r.size)
    step = nper // 2
    win = np.hanning(nper)
    segs = [r[i:i + nper] for i in range(0, r.size - nper + 1, step)]
    ps = [np.abs(np.fft.rfft((x - x.mean()) * win)) ** 2 for x in segs]
    return np.fft.rfftfreq(nper, 1 / fs), np.mean(ps, axis=0) / (fs * np.sum(win ** 2)) * 2


def _fig_spectra(inp, resid, after, floors, signals, out):
    fig, axes = plt.subplots(1, len(signals), figsize=(4.2 * len(signals), 3.2), squeeze=False)
    fs = inp.fs()
    for ax, s in zip(axes[0], signals):
        for r, lab in ((resid[s], "nominal"), (after[s][0], f"after {after[s][1]}")):
            acc = None
            for seg in inp.segs:
                x = np.nan_to_num(r[seg])
                f, p = _welch(x, fs)
                acc = p if acc is None else acc + p
            ax.loglog(f[1:], acc[1:] / len(inp.segs), lw=0.8, label=lab)
        ax.axhline(2 * floors[s] ** 2 / fs, color="k", ls="--", lw=0.8, label="noise floor")
        ax.set_title(f"{s} residual PSD", fontsize=9)
        ax.set_xlabel("Hz")
        ax.set_ylabel(f"{M.UNITS[s]}^2/Hz")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out / "spectra.png")


def _fig_overlay(inp_ho, signal, pred_nom, pred_after, label, out):
    ti = int(np.argmax([np.std(inp_ho.meas[signal][s] - pred_nom[s]) if np.all(np.isfinite(pred_nom[s])) else 0
                        for s in inp_ho.segs]))
    s = inp_ho.segs[ti]
    t = inp_ho.t[s]
    y = inp_ho.meas[signal][s]
    fig, axes = plt.subplots(2, 1, figsize=(11, 5), sharex=True)
    axes[0].plot(t, y, lw=0.5, color="0.5", label="measured")
    axes[0].plot(t, pred_nom[s], lw=0.8, label="nominal")
    axes[0].plot(t, pred_after[s], lw=0.8, label=label)
    axes[0].set_ylabel(f"{signal} [{M.UNITS[signal]}]")
    axes[0].set_title(f"held-out trial {inp_ho.names[ti]}: before / after", fontsize=9)
    axes[0].legend(fontsize=7)
    axes[1].plot(t, y - pred_nom[s], lw=0.5, label="residual, nominal")
    axes[1].plot(t, y - pred_after[s], lw=0.5, label=f"residual, {label}")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out / f"overlay_{signal}.png")


def _fmt(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def write_report(out: Path, result: dict, arrays: dict, ds) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    inp, inp_ho = arrays["inp_all"], arrays["inp_ho"]
    signals = [w["signal"] for w in result["where"]]
    resid = arrays["resid_all"]
    floors = {s: result["noise_floor"][s]["sigma"] for s in signals}
    after, figs = {}, []
    for s in signals:
        row = _best_for(result, s)
        eid = None if row["effect"] == CALIBRATION_ONLY else row["effect"]
        pred = F.predict(inp, s, eid, row["params"])
        after[s] = (np.where(inp.mask(s), inp.meas[s] - pred, np.nan), row["effect"])
    figs.append(("Residual against strain per pressure band (red shortening, blue lengthening)",
                 _fig_residual_vs_strain(inp, resid, signals, out)))
    if "force" in signals:
        figs.append(("Force-residual loops on three trials, before and after the best force candidate",
                     _fig_hysteresis(inp, np.nan_to_num(resid["force"]), np.nan_to_num(after["force"][0]),
                                     after["force"][1], out)))
    figs.append(("Residual spectra before and after, with the estimated noise floor",
                 _fig_spectra(inp, resid, after, floors, signals, out)))
    for s in signals:
        row = _best_for(result, s)
        if s != result.get("verdict_signal") and not result["gap"].get(s):
            continue
        eid = None if row["effect"] == CALIBRATION_ONLY else row["effect"]
        nom = M.nominal(inp_ho, None, (s,))[s]
        figs.append((f"Held-out overlay, {s}: measured, nominal and {row['effect']}",
                     _fig_overlay(inp_ho, s, nom, F.predict(inp_ho, s, eid, row["params"]), row["effect"], out)))
    md = _markdown(result, figs)
    path = out / "report.md"
    atomic_write_text(path, md)
    return path


def _unexplained_md(res) -> list:
    L = []
    for u in res["unexplained"]:
        g = u["gap"]
        L += ["", f"### Unexplained {u['signal']} gap", "",
              f"NRMSE train {g['train_nrmse']:.4g} ({_fmt(g['train_over_floor'])} x floor), held-out "
              f"{g['heldout_nrmse']:.4g} ({_fmt(g['heldout_over_floor'])} x floor).", "",
              "Best candidates (held-out gap closed / train gap closed): " + ", ".join(
                  f"`{c['effect']}` {_fmt(c['gap_closed'], 2)} / {_fmt(c['gap_closed_train'], 2)}"
                  for c in u["best_candidates"]) + ".", "", "Points to:", ""]
        L += [f"- {h}" for h in u["points_to"]]
        top = sorted(u["where"]["trials"], key=lambda x: -x["excess_share"])[:3]
        L += ["", "Trials holding most of the excess: " + ", ".join(
            f"{x['trial']} ({x['split']}, {x['excess_share']:.0%})" for x in top) + "."]
        sp = u["character"]["spectrum"]
        if sp.get("peak_hz"):
            L.append(f"Residual spectrum: excess peaks at {sp['peak_hz']:.2f} Hz ({sp['share_within_1Hz']:.0%} "
                     f"within 1 Hz; {sp['share_above_5Hz']:.0%} above 5 Hz).")
        dep = u["character"]["dependence"]
        L += ["", "| input | correlation | share of variance in 5 bins |", "|---|---|---|"]
        L += [f"| {k} | {x['corr']:+.2f} | {x['share_of_variance']:.2f} |" for k, x in dep.items()]
    return L


def _markdown(res, figs) -> str:
    L = ["# Dynamometer sim-to-real diagnosis", "", f"Dataset: `{res['dataset']}`", ""]
    v = res["verdict"]
    if v == "none":
        L.append("**Verdict: none** - no significant gap: every residual, train and held-out, is at the "
                 "sensor-noise floor.")
    elif v == "unexplained":
        L.append("**Verdict: unexplained** - a significant gap that no candidate closes enough of "
                 f"(an explanation must close {res['thresholds']['explain_min_heldout_gap_closed']:.0%} of the "
                 "held-out gap). Do not read the nominal model as right.")
        L += _unexplained_md(res)
    else:
        d = res["verdict_detail"]
        if res.get("validated_on_heldout") is False:
            L.append("The gap is in the train trials only: this verdict is not validated on held-out trials.")
        L.append(f"**Verdict: `{v}`** on the {res['verdict_signal']} signal. Held-out NRMSE "
                 f"{d['heldout_nrmse_before']:.4g} -> {d['heldout_nrmse_after']:.4g} "
                 f"(floor {d['floor_nrmse']:.4g}), gap closed {_fmt(d['gap_closed'], 3)}.")
        L.append("")
        L.append("Parameters: " + ", ".join(f"`{k}` = {val:.4g}" for k, val in d["params"].items()))
        if v in REGISTRY:
            row = next(r for r in res["ranking"] if r["effect"] == v)
            sg = row.get("signature", {})
            L += ["", f"Signature expected: {REGISTRY[v].signature}.",
                  f"Observed: correlation of the calibration-only residual with `{sg.get('regressor')}` = "
                  f"{_fmt(sg.get('corr'), 3)} (sign {'as expected' if sg.get('sign_ok') else 'NOT as expected'})."]
    if res.get("unexplained") and v != "unexplained":
        L += _unexplained_md(res)
    for x in res.get("train_only_gap", []):
        L.append(f"\nThe {x} gap is significant in the train trials only (held-out trials at the floor).")
    if res.get("untestable"):
        L += ["", "Not testable on these data (not fitted, not ranked):", ""]
        L += [f"- `{u['effect']}`: {u['reason']}" for u in res["untestable"]]
    L += ["", "## Where: size of the gap", "",
          "| signal | train NRMSE | held-out NRMSE | floor NRMSE | LF excess ratio | significant gap |",
          "|---|---|---|---|---|---|"]
    for w in res["where"]:
        L.append(f"| {w['signal']} | {w['nrmse']['train']:.4g} | {w['nrmse']['heldout']:.4g} | {w['floor_nrmse']:.4g} "
                 f"| {w['lf_excess_ratio']:.3g} | {_fmt(w['significant_gap'])} |")
    for s, why in res.get("signals_not_tested", {}).items():
        L.append(f"\n{s}: not tested ({why}).")
    L += ["", "NRMSE = RMS residual / standard deviation of the measured signal over all trials. "
          "LF excess ratio = residual energy below 25 Hz over what white noise at the floor puts there.", ""]
    L += ["## Which: candidates, ranked by held-out gain", "",
          "| effect | signal | held-out NRMSE before | after | gap closed | dBIC vs nominal | dBIC vs calibration | "
          "significant | signature corr |", "|---|---|---|---|---|---|---|---|---|"]
    for r in res["ranking"]:
        sg = r.get("signature", {})
        L.append(f"| {r['effect']} | {r['signal']} | {r['heldout_nrmse_before']:.4g} | {r['heldout_nrmse_after']:.4g} "
                 f"| {_fmt(r['gap_closed'], 3)} | {r['delta_bic_vs_nominal']:.4g} | {_fmt(r['delta_bic_vs_calibration'])} "
                 f"| {_fmt(r['significant'])} | {_fmt(sg.get('corr'), 3)} |")
    L += ["", "### Effect signatures", ""]
    for e in REGISTRY.values():
        L.append(f"- `{e.id}` ({e.signal}): {e.signature}. Model: {e.physics}.")
    for w in res["where"]:
        if not w["significant_gap"]:
            continue
        L += ["", f"## Where the {w['signal']} gap lives", "",
              "Share of residual energy (and of the excess over the noise floor) per regime:", "",
              "| regime | bin | samples | energy share | excess share |", "|---|---|---|---|---|"]
        for dim, bins in w["regimes"].items():
            if dim == "omitted":
                continue
            for b in bins:
                L.append(f"| {dim} | {b['label'].replace('|', chr(92) + '|')} | {b['sample_share']:.2f} | {b['energy_share']:.2f} | "
                         f"{b['excess_share']:.2f} |")
        L += ["", "| frequency band | energy share | excess share |", "|---|---|---|"]
        for b in w["frequency"]["bands"]:
            L.append(f"| {b['label']} | {b['energy_share']:.2f} | {b['excess_share']:.2f} |")
        if w["regimes"].get("omitted"):
            L += ["", "Bins left out (the data do not populate them): " + "; ".join(w["regimes"]["omitted"]) + "."]
        coh = w["frequency"]["coherence_lf"]
        L += ["", "Mean coherence below 25 Hz with: " + ", ".join(f"{k} {val:.2f}" for k, val in coh.items())]
        if "hysteresis" in w:
            L += ["", "Loop width (lengthening minus shortening residual) per pressure band: " + "; ".join(
                f"{h['label']}: {_fmt(h['width_N'], 3)} N ({_fmt(h['width_per_PA'], 3)} per n P pi r0^2)"
                for h in w["hysteresis"]) + ". Friction keeps the per-unit width constant; damping does not."]
    L += ["", "## Noise floor", "", "| signal | sigma | unit | sigma (differencing) | channel sigma |", "|---|---|---|---|---|"]
    for s, nf in res["noise_floor"].items():
        L.append(f"| {s} | {nf['sigma']:.4g} | {nf['unit']} | {nf['sigma_differencing']:.4g} | {nf['channel_sigma']:.4g} |")
    L += ["", "## Figures", ""]
    for cap, name in figs:
        L += [f"![{cap}]({name})", "", f"*{cap}*", ""]
    if res.get("notices"):
        L += ["## Notices", ""] + [f"- {n}" for n in res["notices"]]
    return "\n".join(L) + "\n"
