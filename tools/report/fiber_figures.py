"""The paper's Figs. 4 and 5 for one fiber, and the fit's own figures with its data.

Fig. 4: blocked force and free contraction against pressure (the two fits).
Fig. 5: isobaric tension against contraction at 15, 45 and 75 psi, ideal (Eq. 4, from r0 and
alpha0) against tuned (Eqs. 6-7), and the lengthening branch of the fiber's hysteresis loop
(kernels.hysteretic_tension: the stretch branch sits as far above virtual work as the tuned
contraction branch sits below it; drawn in its rate-independent limit, |v| >> v_slip).
psi, lbf and inches at this edge only (actuators/units.py). No physics here: kernels only.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.fiber_fit_model import force_series, tension_series
from mckibben_biped.actuators.units import N_to_lbf, Pa_to_psi, m_to_in, psi_to_Pa
from mckibben_biped.tools.io.files import save_figure

PAPER_PSI = (15.0, 45.0, 75.0)
FIG_NAMES = ("fig4_blocked_free.png", "fig5_isobaric.png")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _tuned(f: FiberParams, P, eps):
    P = np.broadcast_to(np.asarray(P, float), np.shape(eps)).copy()
    eps = np.asarray(eps, float)
    return force_series(P, eps, np.ones_like(eps), f.alpha0_rad, f.blocked_force_fit.as_array(),
                        f.free_strain_fit.as_array())


def _lengthening(f: FiberParams, P, eps):
    eps = np.asarray(eps, float)
    v = np.full(eps.shape, -1e3 * max(f.friction_slip_m_s, 1e-6))   # far past the slip speed
    return tension_series(np.full(eps.shape, float(P)), eps, v, np.ones_like(eps), np.zeros(eps.shape, np.bool_),
                          f.r0_m, f.alpha0_rad, f.blocked_force_fit.as_array(), f.free_strain_fit.as_array(),
                          f.friction_slip_m_s)


def _ideal(f: FiberParams, P, eps):
    return np.array([K.ideal_force(P, e, f.r0_m, f.alpha0_rad) for e in np.asarray(eps)])


def fig4(f: FiberParams, path, band: dict | None = None, points: list | None = None) -> Path:
    """Blocked force and free contraction vs pressure. band: the fit's curves with 95 % half-widths;
    points: (pressure_Pa, blocked_N or None, free_strain or None) measured per test."""
    plt = _plt()
    p_hi = max(f.rating_Pa, psi_to_Pa(max(PAPER_PSI)))
    P = np.linspace(f.fit_min_Pa, p_hi, 200)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.5, 4))
    a1.plot(Pa_to_psi(P), N_to_lbf(f.blocked_force_fit(P)), label="tuned fit Fmax(P)")
    ideal = np.pi * f.r0_m ** 2 * P * np.subtract(*K.fiber_ab(f.alpha0_rad))
    a1.plot(Pa_to_psi(P), N_to_lbf(ideal), "--", label="ideal pi r0^2 P (a-b)")
    a2.plot(Pa_to_psi(P), m_to_in(f.free_strain_fit(P) * f.l0_m), label="tuned fit eps_max(P) l0")
    a2.axhline(m_to_in(K.ideal_free_strain(f.alpha0_rad) * f.l0_m), ls="--", color="C1", label="ideal")
    if band:
        for ax, key, conv in ((a1, "blocked_force_N", N_to_lbf), (a2, "free_strain", lambda e: m_to_in(e * f.l0_m))):
            c = band[key]
            pp, v, h = (np.asarray(c[k]) for k in ("pressure_Pa", "value", "ci95_half"))
            ax.fill_between(Pa_to_psi(pp), conv(v - h), conv(v + h), alpha=0.3, color="C0", label="95 % band")
    for p, fb, fe in points or []:
        if fb is not None:
            a1.plot(Pa_to_psi(p), N_to_lbf(fb), "ko", ms=4)
        if fe is not None:
            a2.plot(Pa_to_psi(p), m_to_in(fe * f.l0_m), "ko", ms=4)
    for ax, yl in ((a1, "blocked force (lbf)"), (a2, "free contraction (in)")):
        ax.set_xlabel("pressure (psi)")
        ax.set_ylabel(yl)
        ax.legend(fontsize=8)
    fig.suptitle(f"Blocked force and free contraction vs pressure (cf. paper Fig. 4); l0 = {m_to_in(f.l0_m):.1f} in")
    save_figure(fig, path)
    return Path(path)


def fig5(f: FiberParams, path, psi=PAPER_PSI, tests: list | None = None) -> Path:
    """Isobaric tension vs contraction: ideal against tuned (contraction branch) and the lengthening
    branch at each pressure; measured tests drawn over it (shortening dots, lengthening crosses)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.6))
    for i, p in enumerate(psi):
        P = psi_to_Pa(p)
        emax = float(K.poly(f.free_strain_fit.as_array(), P))
        e = np.linspace(0.0, max(emax, K.ideal_free_strain(f.alpha0_rad)), 200)
        col = f"C{i}"
        ax.plot(m_to_in(e * f.l0_m), N_to_lbf(_tuned(f, P, e)), color=col, label=f"{p:g} psi tuned")
        ax.plot(m_to_in(e * f.l0_m), N_to_lbf(_ideal(f, P, e)), "--", color=col, lw=0.9, label=f"{p:g} psi ideal")
        ax.plot(m_to_in(e * f.l0_m), N_to_lbf(_lengthening(f, P, e)), ":", color=col, label=f"{p:g} psi lengthening")
    for t in tests or []:
        if t.kind != "isobaric":
            continue
        sh, ln = t.direction >= 0, t.direction < 0
        per = t.force_N / t.active_fibers
        ax.plot(m_to_in(t.contraction_m[sh]), N_to_lbf(per[sh]), ".", ms=2, color="k", alpha=0.5)
        if ln.any():
            ax.plot(m_to_in(t.contraction_m[ln]), N_to_lbf(per[ln]), "x", ms=2, color="grey", alpha=0.5)
    ax.set_xlabel("contraction (in)")
    ax.set_ylabel("tension (lbf)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Isobaric tension vs contraction: ideal, tuned, lengthening (cf. paper Fig. 5)")
    save_figure(fig, path)
    return Path(path)


def paper_figures(f: FiberParams, out_dir) -> list[Path]:
    out_dir = Path(out_dir)
    return [fig4(f, out_dir / FIG_NAMES[0]), fig5(f, out_dir / FIG_NAMES[1])]


def _test_points(f: FiberParams, tests) -> list:
    """Per isobaric test: the largest per-fiber force near zero contraction (blocked) and the
    contraction where the shortening force falls to 2 % of it (free), for Fig. 4's dots."""
    pts = []
    for t in tests:
        if t.kind != "isobaric":
            continue
        P = float(np.median(t.pressure_Pa))
        per = t.force_N / t.active_fibers
        sh = t.direction >= 0
        low = sh & (t.eps < 0.02)
        fb = float(np.median(per[low])) if low.any() else None
        free = sh & (per < 0.02 * (fb or np.max(per)))
        fe = float(np.min(t.eps[free])) if free.any() else None
        pts.append((P, fb, fe))
    return pts


def fit_plots(out: dict, tests: list, out_dir) -> list[Path]:
    """The fit's Figs. 4 and 5 with the tests drawn over them (needs a complete fiber block)."""
    from mckibben_biped.tools.rig.fiber_tests import fiber_from_block
    out_dir = Path(out_dir)
    if out["fiber"] is None:
        return []
    f = fiber_from_block(out["fiber"])
    return [fig4(f, out_dir / FIG_NAMES[0], band=out["fit"]["curves"], points=_test_points(f, tests)),
            fig5(f, out_dir / FIG_NAMES[1],
                 psi=sorted({round(Pa_to_psi(float(np.median(t.pressure_Pa))), 1) for t in tests
                             if t.kind == "isobaric"}) or PAPER_PSI, tests=tests)]
