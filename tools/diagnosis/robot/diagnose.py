"""Sim-to-real gap diagnosis on walking-robot run folders: where the gap is, which effect, how far.

    diagnose_run(run_dir, nominal_model=None) -> dict

Method (docs/diagnosis_robot.md):
1. Replay the run's documented config (run_folder.REPLAY_FIELDS) on the nominal MJCF for
   the first min(N, max_cycles) whole gait cycles of the log (of a run that fell, the cycles
   ending FALL_MARGIN_S before the fall; with fewer than MIN_CYCLES of them nothing is ranked,
   every candidate is untestable and the inverse dynamics gives the verdict). Then the
   per-joint inverse-dynamics residuals (inverse_dynamics), which need no re-simulation.
2. Features: every channel (joint angle, muscle pressures, flows, active fibers, per-joint
   supply power, foot normal forces) as means over 2 % bins of each cycle. A channel's
   residual is divided by its scale s = sqrt(sigma_bin^2 + (RESOLUTION_FLOOR * spread)^2): sigma_bin is
   the measurement noise of a bin mean (from the log's own high-frequency content), spread
   the channel's 1-99 % range, RESOLUTION_FLOOR = 0.5 % a resolution floor so that a noise-free log
   still gives finite weights and no signal kind swamps the others.
3. Train = the first 60 % of the cycles, held out = the rest.
4. Screen: each candidate simulated once per parameter at a reference magnitude, and at its
   mirror (-ref) where the bounds allow an error either way (mass, supply offset, ground
   friction); the train residual is projected on the changes it produces (bounded linear
   least squares, one linear piece per side) = a signature match with a linear estimate.
5. Fit: the best TOP_K of the screen are re-fitted on train with a bounded optimiser on
   re-simulations (a scan along the screen estimate, and for 2 parameters along each one's own
   estimate too, then minimize_scalar for 1 parameter, least_squares for 2). The screen's and the fits' replays stop after the train cycles;
   each fitted candidate gets one full replay for its held-out score. The others are
   reported as screened, with no held-out score. Screen replays and fits run in forked
   workers when there are (default_workers). No significant gap: nothing is screened.
6. Score on held-out cycles: BIC-equivalent n ln(RSS/n) + k ln(n) with n the number of
   held-out (cycle, bin) pairs (the channels of one bin are strongly correlated, so a bin
   counts as one observation). Significant: dBIC > 10 vs the nominal, combined gap closed
   >= 0.25 (above the noise floor and the replay's own drift a hair apart, HAIR_U) and the
   nominal held-out gap above 1.5x the noise floor. A named candidate must also fit the train
   cycles best, move the replay more than 1.5x a hair does (distinct_from_nominal), and not be
   contradicted by the inverse dynamics (id_check).
"""
from __future__ import annotations

import math
import time

import numpy as np

from mckibben_biped.gaits import JOINTS
from . import run_folder as D
from . import inverse_dynamics as RID
from .effects import REGISTRY, Setup, Simulator

RESOLUTION_FLOOR = 0.005
TRAIN_FRACTION = 0.6
MAX_CYCLES = 8
TOP_K = 3
SIG_DBIC = 10.0
SIG_GAP_CLOSED = 0.25
SIG_ABOVE_FLOOR = 1.5
# An explanation must close this share of the combined held-out gap (the significance rule's own
# SIG_GAP_CLOSED); below it the verdict is `unexplained`. The right answers of the robot benchmark
# closed 0.43-1.0 (median 0.77) before sysid, and the fragile ground-contact case 0.3-0.5 since;
# the outside-list spring, shank and sole of this version closed 0.09, 0.03 and 0.05.
EXPLAIN_MIN = SIG_GAP_CLOSED
KINDS = ("angle", "pressure", "flow", "fibers", "power", "force")
# The fits search on the train cycles' mean cycle in 10 % phase bins (BinnedRunGap.fit_resid), not
# on every (cycle, 2 % bin): valve switching and fiber recruitment make the per-cycle residual
# jump with the smallest parameter change (a knee friction 1 % off its truth left 31 % of the
# nominal's train RSS, 30 % off 35 %: flat but for a needle at the truth), so a search on it
# picks a point of a plateau; the mean cycle's coarse profile grows steadily with the parameter
# error (1 %: 365, 10 %: 850-1060, 50 %: 1700; nominal 9660, truth 1.3). Scores are unchanged.
FIT_PHASE_BINS = 10
# The score's floor includes the replay's own switching: a replay that is not bit-identical to the
# one that made a log drifts from it cycle by cycle (valve switching and fiber recruitment flip at
# the smallest change), so even the right effect at parameters a hair from the truth leaves more
# than the sensor noise (a shank mass 7e-5 off its truth closed 0.31 of the gap, the truth 1.01).
# Each fitted candidate is replayed twice more with its scaled parameters moved by +-HAIR_U (0.1 %
# of the reference step: 1.5 mN m of friction loss, 2.5e-4 of a mass scale, far below any fit's
# resolution); the held-out gap between its replay and those two is what a replay of that
# parameter set can reproduce, and it is added (in quadrature, independent of the sensor noise) to
# the noise floor of the gap closed: (before - after) / (before - sqrt(floor^2 + drift^2)).
HAIR_U = 1e-3


class BinnedRunGap:
    """Everything fixed for one diagnosis: the log's features, scales, the simulator."""

    def __init__(self, log: D.RobotLog, nominal_model=None, max_cycles: int = MAX_CYCLES):
        import mckibben_biped.gaits as gaits
        self.log = log
        self.cycle = gaits.load_gait(log.cfg.gait, **log.cfg.gait_options())
        # whole cycles of the log; of a run that fell, those before the collapse (run_folder.FALL_MARGIN_S)
        self.n_cycles = max(1, min(log.usable_cycles, int(max_cycles)))
        # fewer than MIN_CYCLES (a run that fell early): no held-out cycles, nothing can be ranked
        self.short = self.n_cycles < D.MIN_CYCLES
        self.n_train = self.n_cycles if self.short else \
            max(2, min(self.n_cycles - 1, int(round(TRAIN_FRACTION * self.n_cycles))))
        self.duration = self.n_cycles * log.period_s
        self.chans = D.channels(log)
        self.Y, cnt = D.binned(log.cols, self.chans, log, self.n_cycles)
        nwin = int(round(self.duration / log.dt))
        self.sigma = np.array([D.noise_sigma(D.channel_values(log.cols, c, log)[:nwin]) for c in self.chans])
        n_bin = float(np.median(cnt))
        self.sigma_bin = self.sigma / math.sqrt(max(n_bin, 1.0))
        flat = self.Y.reshape(-1, len(self.chans))
        spread = np.percentile(flat, 99, axis=0) - np.percentile(flat, 1, axis=0)
        spread[spread <= 0] = 1.0
        self.scale = np.sqrt(self.sigma_bin ** 2 + (RESOLUTION_FLOOR * spread) ** 2)
        self.kind = np.array([c.kind for c in self.chans])
        self.joint = np.array([c.joint or "ground" for c in self.chans])
        self.sim = Simulator(nominal_model, log.cfg, self.cycle, self.duration)
        self.cache = {}

    # -------------------------------------------------------------- simulation -> features
    def features(self, setup: Setup, part: str = "all"):
        """(Y, RunResult, columns) of one replay. part = "train": the replay stops after the train
        cycles (the screen and the fits score nothing else: 60 % of the simulation cost), and Y
        holds those cycles only. A full replay already simulated serves a train request too."""
        key = (setup.edits, tuple(sorted(setup.cfg.items())), setup.supply_scale)
        if (key, "all") in self.cache:
            Y, res, cols = self.cache[key, "all"]
            return (Y[: self.n_train], res, cols) if part == "train" else (Y, res, cols)
        if (key, part) in self.cache:
            return self.cache[key, part]
        nc = self.n_train if part == "train" else self.n_cycles
        dur = nc * self.log.period_s
        res, cols = self.sim.run(setup, dur if part == "train" else None)
        n = int(round(dur / self.log.dt))
        if cols["time_s"].size < n:   # fell: hold the last sample, the gap shows it
            pad = n - cols["time_s"].size
            cols = {k: (np.arange(n) * self.log.dt if k == "time_s" else np.pad(v, (0, pad), mode="edge"))
                    for k, v in cols.items()}
        Y, _ = D.binned(cols, self.chans, self.log, nc)
        out = (Y, res, cols)
        self.cache[key, part] = out
        return out

    def resid(self, Y, part=None):
        if part == "train":
            return (self.Y[: self.n_train] - Y[: self.n_train]) / self.scale
        r = (self.Y - Y) / self.scale
        if part == "heldout":
            return r[self.n_train:]
        return r

    def rss(self, Y, part):
        return float(np.sum(self.resid(Y, part) ** 2))

    def fit_resid(self, Y):
        """The fits' objective: log minus replay of the train cycles' mean cycle, averaged over
        FIT_PHASE_BINS phase bins, in units of the channel scales (FIT_PHASE_BINS above)."""
        w = D.N_BINS // FIT_PHASE_BINS
        d = self.Y[: self.n_train].mean(axis=0) - Y[: self.n_train].mean(axis=0)
        return (d[: w * FIT_PHASE_BINS].reshape(FIT_PHASE_BINS, w, -1).mean(axis=1) / self.scale).ravel()

    def floor_rss(self, part):
        n = self.n_train if part == "train" else self.n_cycles - self.n_train
        return float(n * D.N_BINS * np.sum((self.sigma_bin / self.scale) ** 2))

    # -------------------------------------------------------------- physical gaps
    def angle_gap(self, Y, part="heldout"):
        sl = slice(self.n_train, None) if part == "heldout" else slice(0, self.n_train)
        Y = Y[: self.n_cycles]
        m = self.kind == "angle"
        return float(np.sqrt(np.mean((self.Y[sl][..., m] - Y[sl][..., m]) ** 2)))

    def angle_floor(self):
        return float(np.sqrt(np.mean(self.sigma_bin[self.kind == "angle"] ** 2)))

    def energy(self, Y, part="heldout"):
        """Supply energy (J) of the held-out cycles from the binned per-joint supply power."""
        sl = slice(self.n_train, None) if part == "heldout" else slice(0, None)
        m = self.kind == "power"
        return float(np.sum(Y[sl][..., m]) * self.log.period_s / D.N_BINS)

    def energy_floor(self, part="heldout"):
        n = (self.n_cycles - self.n_train if part == "heldout" else self.n_cycles) * self.log.period_s / self.log.dt
        m = self.kind == "power"
        return float(math.sqrt(np.sum(self.sigma[m] ** 2) * n) * self.log.dt)


def _vals(effect, u):
    return {p.name: float(np.clip(p.nominal + ui * (p.ref - p.nominal), p.lo, p.hi)) for p, ui in zip(effect.params, u)}


def _ubounds(effect):
    lo, hi = [], []
    for p in effect.params:
        d = p.ref - p.nominal
        a, b = (p.lo - p.nominal) / d, (p.hi - p.nominal) / d
        lo.append(min(a, b)); hi.append(max(a, b))
    return np.array(lo), np.array(hi)


def _sides(eff):
    """Per parameter, the signs of u screened: +1 always, -1 too where the bounds leave at least
    half the reference step below the nominal (a mass or supply error may go either way, and
    the response is not odd: recruitment steps and saturation make +ref a poor mirror of -ref)."""
    lo, _ = _ubounds(eff)
    return [(1.0, -1.0) if lo[i] <= -0.5 else (1.0,) for i in range(len(eff.params))]


# ------------------------------------------------------------------ worker processes
# The screen's replays are independent, and so are the top-K fits: forked workers run them on
# copies of the BinnedRunGap (the compiled model and callbacks come along with the fork; each child
# installs them in its own process when it steps). Only the features Y come back. The results
# are those of the serial path (the same deterministic replays); workers = 1 runs in-process.
_PB = None


def default_workers() -> int:
    import os
    env = os.environ.get("MCKIBBEN_DIAG_WORKERS")
    if env and env.isdigit() and int(env) >= 1:
        return int(env)
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(n, 4))


def _w_features(args):
    setup, part = args
    s0 = _PB.sim.sim_s
    return _PB.features(setup, part)[0], _PB.sim.sim_s - s0


def _w_fit(args):
    eid, tgt, u0, axes = args
    n0, s0 = _PB.sim.n_sims, _PB.sim.sim_s
    u, info = fit(_PB, REGISTRY[eid], tgt, u0, axes)
    return u, info, _PB.sim.n_sims - n0, _PB.sim.sim_s - s0


def _pool(pb: BinnedRunGap, workers: int):
    global _PB
    if workers <= 1:
        return None
    import multiprocessing as mp
    _PB = pb
    try:
        return mp.get_context("fork").Pool(workers)
    except (ValueError, OSError):
        return None


def _prefetch(pb: BinnedRunGap, pool, setups, part: str):
    """Run the replays of `setups` in the workers and keep their features in pb.cache."""
    todo, seen = [], set()
    for st in setups:
        key = (st.edits, tuple(sorted(st.cfg.items())), st.supply_scale)
        if (key, part) in pb.cache or (key, "all") in pb.cache or key in seen:
            continue
        seen.add(key)
        todo.append((key, st))
    if pool is None or not todo:
        return
    for (key, _), (Y, sim_s) in zip(todo, pool.map(_w_features, [(st, part) for _, st in todo], chunksize=1)):
        pb.cache[key, part] = (Y, None, None)
        pb.sim.n_sims += 1
        pb.sim.sim_s += sim_s


def screen_setups(pb: BinnedRunGap):
    out = []
    for eid, eff in REGISTRY.items():
        sides = _sides(eff)
        for tgt in eff.targets():
            for i, p in enumerate(eff.params):
                for sgn in sides[i]:
                    u = np.zeros(len(eff.params)); u[i] = sgn
                    out.append(eff.apply(Setup(), tgt, _vals(eff, u)))
    return out


def screen(pb: BinnedRunGap, Ynom, pool=None):
    """Signature match: one simulation per parameter and direction at its reference magnitude."""
    import itertools
    from scipy.optimize import lsq_linear
    _prefetch(pb, pool, screen_setups(pb), "train")
    r0 = pb.resid(Ynom, "train").ravel()
    rss0 = float(r0 @ r0)
    out = []
    for eid, eff in REGISTRY.items():
        sides = _sides(eff)
        lo, hi = _ubounds(eff)
        for tgt in eff.targets():
            sig = {}
            for i, p in enumerate(eff.params):
                for sgn in sides[i]:
                    u = np.zeros(len(eff.params)); u[i] = sgn
                    Y, _, _ = pb.features(eff.apply(Setup(), tgt, _vals(eff, u)), "train")
                    # residual = log - sim; the change the effect makes per unit u on that side
                    sig[i, sgn] = (Y - Ynom[: pb.n_train]) / pb.scale * sgn
            best = None
            for combo in itertools.product(*sides):      # one linear piece per side combination
                full = np.stack([sig[i, sgn] for i, sgn in enumerate(combo)], axis=-1)   # (C_train, B, K, n)
                A = full.reshape(-1, len(eff.params))
                # a one-sided parameter keeps its full bounds; a two-sided one is split at u = 0
                blo = np.array([lo[i] if len(sides[i]) == 1 or sg < 0 else 0.0 for i, sg in enumerate(combo)])
                bhi = np.array([hi[i] if len(sides[i]) == 1 or sg > 0 else 0.0 for i, sg in enumerate(combo)])
                sol = lsq_linear(A, r0, bounds=(blo, bhi))
                rr = r0 - A @ sol.x
                frac = float(rr @ rr) / max(rss0, 1e-300)
                if best is None or frac < best[0]:
                    corr = float(np.max(np.abs(A.T @ r0) / (np.linalg.norm(A, axis=0) * math.sqrt(rss0) + 1e-300)))
                    best = (frac, sol.x, corr, full)
            # each parameter's own estimate with the others at their nominal (1-column fits): two
            # parameters with partly collinear signatures (Coulomb and viscous friction at one joint)
            # share the joint fit's estimate between them, and the fit must also search each axis
            axes = []
            if len(eff.params) > 1:
                for i in range(len(eff.params)):
                    ax = None
                    for sgn in sides[i]:
                        a = sig[i, sgn].reshape(-1, 1)
                        b = (lo[i], hi[i]) if len(sides[i]) == 1 else ((0.0, hi[i]) if sgn > 0 else (lo[i], 0.0))
                        sol = lsq_linear(a, r0, bounds=([b[0]], [b[1]]))
                        rr = r0 - a[:, 0] * sol.x[0]
                        if ax is None or float(rr @ rr) < ax[0]:
                            ax = (float(rr @ rr), float(sol.x[0]))
                    u = np.zeros(len(eff.params)); u[i] = ax[1]
                    axes.append(u)
            out.append({"effect": eid, "target": tgt, "u": best[1], "screen_rss_fraction": best[0],
                        "signature_match": best[2], "signature": best[3], "u_axes": axes})
    out.sort(key=lambda s: s["screen_rss_fraction"])
    return out


def _fit_scipy(pb: BinnedRunGap, eff, tgt, u0, axes=()):
    """Bounded 1-2 parameter fit on the train cycles, re-simulating each trial. axes: the screen's
    one-parameter estimates (the other parameters at nominal), scanned like u0."""
    from scipy.optimize import least_squares, minimize_scalar
    lo, hi = _ubounds(eff)

    # every replay evaluated on the way is kept with its per-cycle train RSS (the score's own form):
    # the search follows the mean cycle (fit_resid), and the point returned is the evaluated one
    # that the per-cycle residual puts first, as the held-out score will judge it
    evals = []

    def Yof(u):
        u = np.clip(np.asarray(u, dtype=float), lo, hi)
        Y = pb.features(eff.apply(Setup(), tgt, _vals(eff, u)), "train")[0]
        evals.append((pb.rss(Y, "train"), tuple(u)))
        return Y

    def best_evaluated():
        return np.array(min(evals)[1])

    obj = lambda Y: float(np.sum(pb.fit_resid(Y) ** 2))
    if len(eff.params) == 1:
        f = lambda x: obj(Yof([x]))
        # the objective is not smooth (recruitment steps) and the screen's linear estimate is biased
        # for saturating effects: scan multiples of it first, then Brent around the best point
        base = u0[0] if abs(u0[0]) > 0.05 else 0.25
        ks = (0.5, 1.0, 1.5, 2.0, 3.0) + ((-1.0,) if len(_sides(eff)[0]) > 1 else ())   # and the mirror
        pts = sorted({float(np.clip(base * k, lo[0], hi[0])) for k in ks})
        vals = [(f(x), x) for x in pts]
        fb, xb = min(vals)
        a, b = sorted((xb / 1.5, xb * 1.5))
        a, b = max(lo[0], a), min(hi[0], b)
        minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 0.01 * (b - a), "maxiter": 10})
        return best_evaluated()
    # 2 parameters: the same scan along the screen's direction (its linear estimate is often short,
    # e.g. for contact), a scan of each parameter alone, then trf from the best point; every point
    # evaluated on the way (scans, Jacobian steps, iterates) is a candidate (best_evaluated; the contact
    # objective is rough: trf alone stalls near its start)
    seen = []

    def r_of(u):
        u = np.clip(np.asarray(u, dtype=float), lo, hi)
        r = pb.fit_resid(Yof(u))
        seen.append((float(r @ r), tuple(u)))
        return r

    u0 = np.clip(np.asarray(u0, dtype=float), lo, hi)
    base = u0 if np.max(np.abs(u0)) > 0.05 else np.full(len(u0), 0.25)
    for k in (0.5, 1.0, 1.5, 2.0, 3.0):
        r_of(base * k)
    # and along each parameter's own axis: the joint estimate of two partly collinear parameters
    # splits the effect between them (e.g. Coulomb friction read as part viscous), and the
    # objective is rough (recruitment switching): trf from a mixed point stays in its valley
    for ax in axes:
        if np.max(np.abs(ax)) > 0.05:
            for k in (0.5, 1.0, 1.5, 2.0, 3.0):
                r_of(np.asarray(ax) * k)
    xb = np.array(min(seen)[1])
    for i in range(len(xb)):        # then each parameter alone from the best scan point
        for k in (0.5, 1.5, 2.0):
            x = xb.copy()
            x[i] = x[i] * k if abs(x[i]) > 0.05 else 0.25 * k
            r_of(x)
    least_squares(r_of, np.array(min(seen)[1]), bounds=(lo, hi), diff_step=0.05, x_scale=1.0, max_nfev=8,
                  method="trf")
    return best_evaluated()


def fit(pb: BinnedRunGap, eff, tgt, u0, axes=()):
    """The bounded re-simulation fit (`_fit_scipy`: a scan, then Brent for one parameter or trf for
    two, the lowest objective (fit_resid) seen kept), then 95 % intervals from `mujoco.sysid.calculate_intervals`
    on a forward-difference Jacobian (step 0.05 in the scaled parameter) at that point.

    Why scipy for the search and sysid only for the intervals: with `mujoco.sysid.optimize` (scipy
    backend, 5 evaluations) in place of Brent / trf, the small benchmark's ground-contact case was
    named mass_error (7/8); the contact objective is rough and the scan-then-Brent search is what
    finds its minimum. Returns (u, info)."""
    from mujoco import sysid
    u = _fit_scipy(pb, eff, tgt, u0, axes)
    lo, hi = _ubounds(eff)

    def r_of(x):
        x = np.clip(np.asarray(x, dtype=float), lo, hi)
        return pb.fit_resid(pb.features(eff.apply(Setup(), tgt, _vals(eff, x)), "train")[0])

    info = {"optimizer": "scan + scipy (Brent / trf) on re-simulations; intervals mujoco.sysid.calculate_intervals",
            "interval_95": None}
    try:
        r0 = r_of(u)
        cols = []
        for i in range(len(u)):
            h = 0.05 if u[i] + 0.05 <= hi[i] else -0.05
            x = np.array(u, dtype=float)
            x[i] += h
            cols.append((r_of(x) - r0) / h)
        _, hw = sysid.calculate_intervals([r0], np.stack(cols, axis=1))
        scale = np.array([abs(p.ref - p.nominal) for p in eff.params])
        info["interval_95"] = {p.name: float(hh * sc) for p, hh, sc in zip(eff.params, np.atleast_1d(hw), scale)}
    except (ValueError, np.linalg.LinAlgError) as e:
        info["error"] = str(e)
    return u, info


def _bic(rss, n, k):
    return n * math.log(max(rss, 1e-300) / n) + k * math.log(n)


def _closed(before, after, floor, drift=0.0):
    """Share of the gap above its floor that a candidate closes. `drift`: the replay's own switching
    drift (HAIR_U), added to the floor in quadrature; None where the gap before is under 2x the
    sensor floor (the effect does not show in that figure) or not above the combined floor."""
    if not (before - floor > 0) or before < 2.0 * floor and floor > 0:
        return None
    d = before - math.hypot(floor, drift)
    if not (d > 0):
        return None
    return float((before - after) / d)


def _hairs(eff, tgt, u):
    """The two setups a hair (HAIR_U in the scaled parameters, inside the bounds) either side of u."""
    lo, hi = _ubounds(eff)
    u = np.asarray(u, dtype=float)
    out = []
    for sgn in (1.0, -1.0):
        uh = u + sgn * HAIR_U
        uh = np.where((uh < lo) | (uh > hi), u - sgn * HAIR_U, uh)   # at a bound: the other side
        out.append(eff.apply(Setup(), tgt, _vals(eff, uh)))
    return out


def replay_drift(pb: BinnedRunGap, Y, hairs: list, ho: str) -> dict:
    """The held-out gap (combined, angle RMS, supply energy) between a replay and its replays a
    hair apart: the mean over the hairs of their squared gaps, in the units of the score."""
    E_ref = pb.energy(Y, ho)
    n = (pb.n_cycles if ho == "train" else pb.n_cycles - pb.n_train) * D.N_BINS
    sl = slice(0, pb.n_train) if ho == "train" else slice(pb.n_train, pb.n_cycles)
    m = pb.kind == "angle"
    g2, a2, e2 = [], [], []
    for Yh in hairs:
        g2.append(float(np.sum(((Y[sl] - Yh[sl]) / pb.scale) ** 2)) / (n * len(pb.chans)))
        a2.append(float(np.mean((Y[sl][..., m] - Yh[sl][..., m]) ** 2)))
        e2.append((pb.energy(Yh, ho) - E_ref) ** 2)
    return {"gap": math.sqrt(np.mean(g2)), "angle_rad": math.sqrt(np.mean(a2)), "energy_J": math.sqrt(np.mean(e2)),
            "hair_u": HAIR_U, "replays": len(hairs)}


def gap_shares(pb: BinnedRunGap, Ysim, label: str) -> dict:
    """Share of the gap per joint, per signal kind, per stance / swing phase and per 2 % bin."""
    r2 = pb.resid(Ysim) ** 2                      # (C, B, K)
    tot = float(r2.sum()) or 1.0
    per_joint = {}
    for jn in list(JOINTS) + ["ground"]:
        m = pb.joint == jn
        if not m.any():
            continue
        ent = {"share": float(r2[..., m].sum() / tot), "signals": {}}
        for k in KINDS:
            mk = m & (pb.kind == k)
            if mk.any():
                dif = (pb.Y[..., mk] - Ysim[..., mk])
                ent["signals"][k] = {"rms": float(np.sqrt(np.mean(dif ** 2))), "share": float(r2[..., mk].sum() / tot)}
        per_joint[jn] = ent
    stance = stance_bins(pb)
    phase = {}
    for jn in JOINTS:
        m = pb.joint == jn
        st = stance[D.leg_of(jn)]
        e = r2[..., m].sum(axis=2)
        phase[jn] = {"stance_share": float(e[st].sum() / tot), "swing_share": float(e[~st].sum() / tot),
                     "stance_fraction_of_time": float(st.mean())}
    leg = {}
    for s in "rl":
        m = np.isin(pb.joint, D.LEGS[s])
        e = r2[..., m].sum(axis=2)
        leg[s] = {"stance_share": float(e[stance[s]].sum() / tot), "swing_share": float(e[~stance[s]].sum() / tot)}
    heat = np.zeros((len(JOINTS), D.N_BINS))
    for j, jn in enumerate(JOINTS):
        heat[j] = r2[..., pb.joint == jn].mean(axis=(0, 2))
    return {"label": label, "per_joint": per_joint, "per_phase": phase, "per_leg": leg,
            "cycle_bins_share": (r2.sum(axis=(0, 2)) / tot).tolist(),
            "heatmap": heat.tolist(), "heatmap_rows": list(JOINTS),
            "stance_source": "foot normal force > 20 N" if pb.log.has_force else "gait phase"}


def stance_bins(pb: BinnedRunGap) -> dict:
    """(C, B) stance flags per leg from the log's binned foot force, else the gait's phase."""
    out = {}
    for s in "rl":
        c = f"foot_{s}.normal_force_N"
        names = [ch.name for ch in pb.chans]
        if c in names:
            out[s] = pb.Y[..., names.index(c)] > D.STANCE_FORCE_N
        else:
            ph = (np.arange(D.N_BINS) + 0.5) / D.N_BINS
            if s == "l":
                ph = (ph + 0.5) % 1.0
            idx = np.searchsorted(pb.cycle.phase, ph, side="right") - 1
            out[s] = np.tile(pb.cycle.right_stance[idx], (pb.n_cycles, 1))
    return out


def energy_block(pb: BinnedRunGap, res_nom, cols_nom) -> dict:
    from mckibben_biped.robot import results
    log = pb.log
    n = int(round(pb.duration / log.dt))
    e_log = {jn: float(np.sum(D.supply_power(log.cols, jn, log.muscles, log.supply_Pa)[:n]) * log.dt) for jn in JOINTS}
    e_sim = {jn: float(np.sum(D.supply_power(cols_nom, jn, log.muscles, log.supply_Pa)[:n]) * log.dt) for jn in JOINTS}
    mass = float(res_nom.robot.mass_kg)
    out = {"window_s": pb.duration, "log_supply_J": sum(e_log.values()), "sim_supply_J": sum(e_sim.values()),
           "per_joint_log_J": e_log, "per_joint_sim_J": e_sim, "mass_kg": mass}
    d_sim = float(cols_nom["torso.x_m"][min(n, cols_nom["torso.x_m"].size) - 1] - cols_nom["torso.x_m"][0])
    out["sim_distance_m"] = d_sim
    out["sim_cot"] = out["sim_supply_J"] / (mass * results.G * d_sim) if d_sim > 0 else None
    if "torso.x_m" in log.cols:
        x = log.cols["torso.x_m"]
        d_log = float(x[min(n, x.size) - 1] - x[0])
        out["log_distance_m"] = d_log
        out["log_cot"] = out["log_supply_J"] / (mass * results.G * d_log) if d_log > 0 else None
    else:
        out["log_distance_m"] = out["log_cot"] = None
    tot = sum(abs(e_log[j] - e_sim[j]) for j in JOINTS) or 1.0
    out["gap_J"] = out["log_supply_J"] - out["sim_supply_J"]
    out["gap_share_per_joint"] = {j: abs(e_log[j] - e_sim[j]) / tot for j in JOINTS}
    return out


def unexplained_verdict(pb: BinnedRunGap, Ynom, ranking, idl, above, above_train) -> dict:
    """{"effect": "unexplained", "joint" | "segment", ...}: where the missing torque lives (the
    inverse-dynamics residuals, which hold up under gait divergence), else where the replay's
    residual is largest (weak: a diverged gait spreads it), the best candidates and how little
    each closes, and what the residual points to."""
    v = {"effect": "unexplained", "joint": None}
    if idl.get("available") and (idl.get("joint") or idl.get("segment")):
        v["joint"] = idl.get("joint")
        if idl.get("segment"):
            v["segment"] = idl["segment"]
        v["localised_by"] = "inverse-dynamics residual in swing (" + (idl.get("note") or "one joint") + ")"
    else:
        r2 = pb.resid(Ynom) ** 2
        names = [c.name for c in pb.chans]
        shares = {jn: float(r2[..., pb.joint == jn].sum()) for jn in JOINTS}
        feet = {s_: float(r2[..., names.index(f"foot_{s_}.normal_force_N")].sum())
                for s_ in "rl" if f"foot_{s_}.normal_force_N" in names}
        jbest = max(shares, key=shares.get)
        # every joint judged in swing and none carrying a residual: friction, springs, backlash, a
        # segment's mass or length all act in swing too, so what is left acts only while a foot
        # is on the ground: the contact of one foot (its sole, its compliance). Which foot: the one
        # whose normal force the replay misses more.
        clean_swing = bool(idl.get("available") and idl.get("per_joint")
                           and all(e.get("chi2") is not None for e in idl["per_joint"].values()))
        if feet and clean_swing:
            v["segment"] = f"foot_{max(feet, key=feet.get)}"
            v["localised_by"] = ("inverse dynamics clean in every joint's swing, so a stance or contact effect; the "
                                 "foot whose normal force holds the larger replay residual")
        else:
            if feet and max(feet.values()) > shares[jbest]:
                v["segment"] = f"foot_{max(feet, key=feet.get)}"
            else:
                v["joint"] = jbest
            v["localised_by"] = ("largest share of the replay residual (weak: the inverse-dynamics residuals do not "
                                 "judge every joint's swing, or show nothing there)")
    v["best_candidates"] = [{"effect": r["effect"], "at": r["joint"] or r["segment"], "gap_closed": r["gap_closed"],
                             "train_rss": r["train_rss"]}
                            | ({"contradicted_by_inverse_dynamics": r["inverse_dynamics_check"]["reason"]}
                               if (r.get("inverse_dynamics_check") or {}).get("contradicted") else {})
                            for r in ranking[:3]]
    v["train_only"] = bool(above_train and not above)
    words = []
    jn = v.get("joint")
    if idl.get("available") and jn and idl["per_joint"].get(jn, {}).get("chi2"):
        e = idl["per_joint"][jn]
        words.append(f"{jn} needs {e['rms_Nm']:.3g} N m RMS of torque in swing that the nominal model does not "
                     f"have (energy {e['energy_J']:+.3g} J over the run: {'dissipated' if e['energy_J'] < 0 else 'supplied'})")
        if e.get("angle_corr") is not None and abs(e["angle_corr"]) >= 0.8:
            words.append(f"it follows the joint angle (correlation {e['angle_corr']:+.2f}, slope "
                         f"{e['angle_slope_Nm_per_rad']:.3g} N m/rad): an elastic element (a spring) at the joint")
        elif e.get("rate_corr") is not None and abs(e["rate_corr"]) >= 0.8:
            words.append(f"it follows the joint rate (correlation {e['rate_corr']:+.2f}): damping of a form "
                         "the list lacks")
    for r in ranking[:1]:
        if r.get("significant") and r.get("train_best") is False:
            words.append(f"{r['effect']} at {r['joint'] or r['segment'] or 'all joints'} closes {r['gap_closed']:.2f} of the "
                         "held-out gap, but another fitted candidate matches the train cycles better: no specific match")
        dn = r.get("distinct_from_nominal")
        if dn and not dn["distinct"]:
            words.append(f"{r['effect']} at {r['joint'] or r['segment'] or 'all joints'} closes {r['gap_closed']:.2f} of the "
                         f"held-out gap, but its replay is {dn['candidate_vs_nominal']:.3g} from the nominal's, not above "
                         f"{dn['factor']:g}x the {dn['nominal_drift']:.3g} two replays a hair apart differ by: "
                         "indistinguishable from the valve switching's own drift")
        if (r.get("inverse_dynamics_check") or {}).get("contradicted"):
            words.append(f"{r['effect']} at {r['joint'] or r['segment'] or 'all joints'} closes {r['gap_closed']:.2f} of the "
                         f"held-out gap but is contradicted by the inverse dynamics: "
                         f"{r['inverse_dynamics_check']['reason']}")
    if v.get("segment"):
        words.append(f"a body property of {v['segment']} (mass distribution, length or contact shape) that no "
                     "mass-scale or contact candidate reproduces")
    v["points_to"] = words
    return v


def id_check(pb: BinnedRunGap, log: D.RobotLog, entry: dict, idl: dict, cols_nom: dict) -> dict:
    """The inverse-dynamics consistency of a fitted candidate (inverse_dynamics.consistency): its full
    replay's logged motion and torque through the same pipeline as the log's, against the log's.
    A contradicted best candidate is not named, and the run is `unexplained`: the list's best
    match of the replay residual is physically wrong, so the gap has a cause outside the list, and
    the next candidates, which match less of the same residual, are not named in its place."""
    import dataclasses
    if not idl.get("available"):
        return {"checked": False, "contradicted": False, "reason": idl.get("reason")}
    eff = REGISTRY[entry["effect"]]
    _, cols = pb.sim.run(eff.apply(Setup(), entry["joint"] or entry["segment"], entry["params"]))
    cand = RID.localise(dataclasses.replace(log, cols=cols), pb.sim.model_path, pb.n_cycles, cols_nom)
    return RID.consistency(idl, cand)


def distinct_from_nominal(pb: BinnedRunGap, entry: dict, Y, Ynom, ho: str) -> dict:
    """Is a candidate's replay further from the nominal's than the nominal's own replays a hair apart
    are (the same candidate at HAIR_U from its nominal values, two replays)? The held-out gap
    between the candidate's and the nominal replay must exceed SIG_ABOVE_FLOOR times that drift,
    the factor the nominal gap must exceed the noise floor by. A candidate that moves the replay no
    more than a hair does is a lottery ticket of the valve switching: it may land closer to the log
    on the held-out cycles without reproducing anything (a 0.30 N m hip_r friction fitted to a sole
    1.38x longer: 5.6 from the nominal, a hair 6.7)."""
    n = (pb.n_cycles if ho == "train" else pb.n_cycles - pb.n_train) * D.N_BINS
    sl = slice(0, pb.n_train) if ho == "train" else slice(pb.n_train, pb.n_cycles)
    g = lambda A, B: math.sqrt(float(np.sum(((A[sl] - B[sl]) / pb.scale) ** 2)) / (n * len(pb.chans)))
    eff = REGISTRY[entry["effect"]]
    hairs = [pb.features(h)[0] for h in _hairs(eff, entry["joint"] or entry["segment"], np.zeros(len(eff.params)))]
    drift = math.sqrt(np.mean([g(Ynom, h) ** 2 for h in hairs]))
    sep = g(Y, Ynom)
    return {"candidate_vs_nominal": sep, "nominal_drift": drift, "factor": SIG_ABOVE_FLOOR,
            "distinct": bool(sep > SIG_ABOVE_FLOOR * drift), "replays": len(hairs)}


def _stage(progress, t0, msg):
    if progress:
        progress(f"[{time.perf_counter() - t0:5.1f} s] {msg}")


def _id_start(s: dict, idl: dict) -> list:
    """A joint friction's fit also starts from the inverse dynamics' own reading of that joint's swing
    residual as a friction loss and a damping (inverse_dynamics.localise `as_friction`): a direct,
    linear estimate of the same two parameters from the logged motion and torque."""
    e = (idl.get("per_joint") or {}).get(s["target"]) if s["effect"] == "joint_friction" else None
    fr = (e or {}).get("as_friction")
    if not fr or not all(math.isfinite(x) for x in fr.values()):
        return []
    eff = REGISTRY["joint_friction"]
    lo, hi = _ubounds(eff)
    pf, pd = eff.params
    u = np.array([(fr["frictionloss_Nm"] - pf.nominal) / (pf.ref - pf.nominal),
                  fr["extra_damping_Nms"] / (pd.ref - pd.nominal)])
    return [np.clip(u, lo, hi)]


def _rank(pb: BinnedRunGap, Ynom, pool, top_k, progress, t0, g):
    """Screen every candidate, fit the best top_k by re-simulation (in the workers when there
    are), score them on the held-out cycles; (ranking, features of the best)."""
    gap, rss_nom, bic_nom, n_ho, g_floor = g["gap"], g["rss_nom"], g["bic_nom"], g["n_ho"], g["g_floor"]
    a_before, a_floor, E_log, e_before, e_floor = g["a_before"], g["a_floor"], g["E_log"], g["e_before"], g["e_floor"]
    above, ho = g["above"], g["ho"]
    scr = screen(pb, Ynom, pool)
    _stage(progress, t0, f"screened {len(scr)} candidate placements ({pb.sim.n_sims} simulations so far)")
    top = scr[:top_k]
    for s_ in top:
        s_["u_axes"] = list(s_["u_axes"]) + _id_start(s_, g.get("idl") or {})
    if pool is not None:
        got = pool.map(_w_fit, [(s["effect"], s["target"], s["u"], s["u_axes"]) for s in top], chunksize=1)
        fits = [(u, info) for u, info, _, _ in got]
        pb.sim.n_sims += sum(x[2] for x in got)
        pb.sim.sim_s += sum(x[3] for x in got)
        _prefetch(pb, pool, [st for s, (u, _) in zip(top, fits)
                             for st in [REGISTRY[s["effect"]].apply(Setup(), s["target"], _vals(REGISTRY[s["effect"]], u))]
                             + _hairs(REGISTRY[s["effect"]], s["target"], u)], "all")
    else:
        fits = [fit(pb, REGISTRY[s["effect"]], s["target"], s["u"], s["u_axes"]) for s in top]
    ranking = []
    fitted_feat = {}
    for i, s in enumerate(scr):
        eff = REGISTRY[s["effect"]]
        k = len(eff.params)
        entry = {"effect": s["effect"], "joint": s["target"] if eff.per == "joint" else None,
                 "segment": s["target"] if eff.per == "segment" else None, "n_params": k,
                 "screen_rss_fraction": s["screen_rss_fraction"], "signature_match": s["signature_match"]}
        if i >= top_k:
            # screened on the train cycles only, never re-simulated over the held-out ones: no
            # held-out score is claimed for it (a linear extrapolation is not a test)
            entry.update({"params": _vals(eff, s["u"]), "fit": "screen only (train cycles, linear estimate)",
                          "train_rss": s["screen_rss_fraction"] * pb.rss(Ynom, "train"), "heldout_rss": None,
                          "heldout_gap_before": gap(rss_nom), "heldout_gap_after": None, "gap_closed": None,
                          "gap_closed_sensor_floor": None, "replay_drift": None,
                          "heldout_angle_gap_before_rad": a_before, "heldout_angle_gap_after_rad": None,
                          "gap_closed_angle": None, "heldout_energy_gap_before_J": e_before,
                          "heldout_energy_gap_after_J": None, "gap_closed_energy": None, "delta_bic": None,
                          "params_interval_95": None, "optimizer": None, "significant": False})
            ranking.append(entry)
            continue
        u, info = fits[i]
        Y = pb.features(eff.apply(Setup(), s["target"], _vals(eff, u)))[0]   # the held-out replay
        _stage(progress, t0, f"fitted {i + 1}/{top_k}: {s['effect']} {s['target'] or ''}".rstrip())
        rss = pb.rss(Y, "heldout")
        dbic = bic_nom - _bic(rss, n_ho, k)
        # what a replay of this parameter set can reproduce (HAIR_U): the score's floor includes it
        dr = replay_drift(pb, Y, [pb.features(h)[0] for h in _hairs(eff, s["target"], u)], ho)
        gc = _closed(gap(rss_nom), gap(rss), g_floor, dr["gap"])
        a_after = pb.angle_gap(Y, ho)
        e_after = abs(pb.energy(Y, ho) - E_log)
        entry.update({"params": _vals(eff, u), "fit": "optimised",
                      "train_rss": pb.rss(Y, "train"), "heldout_rss": rss,
                      "heldout_gap_before": gap(rss_nom), "heldout_gap_after": gap(rss),
                      "gap_closed": gc,
                      # the same against the sensor floor alone (the score before the replay drift)
                      "gap_closed_sensor_floor": _closed(gap(rss_nom), gap(rss), g_floor),
                      "replay_drift": dr,
                      "heldout_angle_gap_before_rad": a_before, "heldout_angle_gap_after_rad": a_after,
                      "gap_closed_angle": _closed(a_before, a_after, a_floor, dr["angle_rad"]),
                      "heldout_energy_gap_before_J": e_before, "heldout_energy_gap_after_J": e_after,
                      "gap_closed_energy": _closed(e_before, e_after, e_floor, dr["energy_J"]),
                      "delta_bic": dbic,
                      "params_interval_95": info.get("interval_95"),
                      "optimizer": info.get("optimizer")})
        entry["significant"] = bool(above and dbic > SIG_DBIC and gc is not None and gc >= SIG_GAP_CLOSED)
        ranking.append(entry)
        fitted_feat[len(ranking) - 1] = Y
    # the re-simulated fits by held-out BIC first, then the screened-only ones by their train fit
    order = sorted(range(len(ranking)), key=lambda i: (ranking[i]["delta_bic"] is None,
                                                       -(ranking[i]["delta_bic"] or 0.0),
                                                       ranking[i]["screen_rss_fraction"]))
    ranking = [ranking[i] for i in order]
    best_Y = fitted_feat[order[0]]
    return ranking, best_Y


def diagnose_run(run_dir, nominal_model=None, max_cycles: int = MAX_CYCLES, top_k: int = TOP_K,
                 log: D.RobotLog | None = None, progress=None, workers: int | None = None) -> dict:
    """progress: a callable taking one line per stage (the CLI prints them on stderr).
    workers: processes for the screen's replays and the fits (default_workers(); 1 = in-process)."""
    t0 = time.perf_counter()
    log = log or D.load_log(run_dir)
    _stage(progress, t0, f"read {log.folder}")
    pb = BinnedRunGap(log, nominal_model, max_cycles)
    Ynom, res_nom, cols_nom = pb.features(Setup())
    _stage(progress, t0, f"nominal replay of {pb.n_cycles} cycles")
    # a run that fell early has no held-out cycles (BinnedRunGap.short): its gap is judged on all of them
    ho = "train" if pb.short else "heldout"
    n_ho = (pb.n_cycles if pb.short else pb.n_cycles - pb.n_train) * D.N_BINS
    rss_nom = pb.rss(Ynom, ho)
    floor_ho = pb.floor_rss(ho)
    bic_nom = _bic(rss_nom, n_ho, 0)
    gap = lambda rss: math.sqrt(rss / (n_ho * len(pb.chans)))
    g_floor = gap(floor_ho)
    a_before, a_floor = pb.angle_gap(Ynom, ho), pb.angle_floor()
    E_log = pb.energy(pb.Y, ho)
    e_before, e_floor = abs(pb.energy(Ynom, ho) - E_log), pb.energy_floor(ho)
    above = gap(rss_nom) > SIG_ABOVE_FLOOR * g_floor
    n_tr_bins = pb.n_train * D.N_BINS
    g_floor_tr = math.sqrt(pb.floor_rss("train") / (n_tr_bins * len(pb.chans)))
    g_tr = math.sqrt(pb.rss(Ynom, "train") / (n_tr_bins * len(pb.chans)))
    above_train = g_tr > SIG_ABOVE_FLOOR * g_floor_tr
    # where the missing torque lives first: it needs no re-simulation (the logged motion and the
    # nominal replay's own through mj_inverse), and it holds when the gait has diverged
    scatter = None
    if pb.short:
        # fell after 1-2 cycles: the scatter of one cycle of a right model from a longer nominal replay
        _, cols_long = pb.sim.run(Setup(), RID.SCATTER_CYCLES * log.period_s)
        scatter = RID.replay_scatter(log, pb.sim.model_path, cols_long, RID.SCATTER_CYCLES)
    idl = RID.localise(log, pb.sim.model_path, pb.n_cycles, cols_nom, scatter)
    _stage(progress, t0, "inverse-dynamics residuals per joint")
    untestable = []
    if pb.short:
        why = (f"{pb.n_cycles} whole gait cycle(s) before the fall: no held-out cycles to score a fit on "
               f"(>= {D.MIN_CYCLES} needed)")
        untestable = [{"effect": eid, "reason": why} for eid in REGISTRY]
        verdict = unexplained_verdict(pb, Ynom, [], idl, above, False) if above else "none"
        if above:
            verdict["points_to"].insert(0, f"the run fell at {log.fall_time_s:.2f} s, the nominal replay walks"
                                        if not res_nom.fell else f"the run fell at {log.fall_time_s:.2f} s")
        return _result(pb, log, verdict, [], Ynom, None, res_nom, cols_nom, idl, untestable, t0, max_cycles,
                       dict(g_floor=g_floor, a_floor=a_floor, e_floor=e_floor, gap_nom=gap(rss_nom), E_log=E_log,
                            g_tr=g_tr, g_floor_tr=g_floor_tr, above=above, above_train=above_train, part=ho))
    g_all = dict(g_floor=g_floor, a_floor=a_floor, e_floor=e_floor, gap_nom=gap(rss_nom), E_log=E_log,
                 g_tr=g_tr, g_floor_tr=g_floor_tr, above=above, above_train=above_train, part=ho)
    if not (above or above_train):
        # no significant gap, train or held-out: `none`, and nothing to rank (no replay spent on it)
        return _result(pb, log, "none", [], Ynom, None, res_nom, cols_nom, idl, untestable, t0, max_cycles, g_all)
    workers = default_workers() if workers is None else max(1, int(workers))
    pool = _pool(pb, workers)
    try:
        ranking, best_Y = _rank(pb, Ynom, pool, top_k, progress, t0,
                                dict(gap=gap, rss_nom=rss_nom, bic_nom=bic_nom, n_ho=n_ho, g_floor=g_floor, idl=idl,
                                     a_before=a_before, a_floor=a_floor, E_log=E_log, e_before=e_before,
                                     e_floor=e_floor, above=above, ho=ho))
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    verdict = "none"
    b = ranking[0]
    explained = bool(b["significant"] and b["gap_closed"] is not None and b["gap_closed"] >= EXPLAIN_MIN)
    # the train and the held-out cycles must agree on the best account: a candidate that leads on the
    # held-out cycles while another fitted one matches the train cycles better is no specific match
    # (a gait shift that many perturbations share). A generated library effect's own candidate fitted
    # its train cycles 5-10x better than the next in the benchmark; a changed sole's best held-out
    # candidate had the highest train residual of the three.
    fitted = [r for r in ranking if r["fit"] == "optimised"]
    b["train_best"] = bool(b["train_rss"] is not None and b["train_rss"] <= min(r["train_rss"] for r in fitted))
    if explained and not b["train_best"]:
        explained = False
    if explained:
        # the named candidate's replay must differ from the nominal's by more than a hair does
        b["distinct_from_nominal"] = distinct_from_nominal(pb, b, best_Y, Ynom, ho)
        _stage(progress, t0, "the best candidate against the nominal's own replay drift")
        explained = b["distinct_from_nominal"]["distinct"]
    if explained:
        # the replay residual alone can be matched in part by a wrong effect (a longer sole by a knee's
        # friction): the named candidate must also need the swing torque the log needs
        b["inverse_dynamics_check"] = id_check(pb, log, b, idl, cols_nom)
        _stage(progress, t0, "inverse-dynamics check of the best candidate")
        explained = not b["inverse_dynamics_check"]["contradicted"]
    if explained:
        verdict = {"effect": b["effect"], "joint": b["joint"]}
        if b["segment"]:
            verdict["segment"] = b["segment"]
        verdict["params"] = b["params"]
        if b.get("params_interval_95"):
            verdict["params_interval_95"] = b["params_interval_95"]
    elif above or above_train:
        verdict = unexplained_verdict(pb, Ynom, ranking, idl, above, above_train)
    return _result(pb, log, verdict, ranking, Ynom, best_Y, res_nom, cols_nom, idl, untestable, t0, max_cycles,
                   dict(g_floor=g_floor, a_floor=a_floor, e_floor=e_floor, gap_nom=gap(rss_nom), E_log=E_log,
                        g_tr=g_tr, g_floor_tr=g_floor_tr, above=above, above_train=above_train, part=ho))


NOT_IN_LIST = {
    "joint_spring": "an elastic element at a joint (torque proportional to its angle)",
    "link_length": "a thigh or shank of another length than the MJCF's",
    "foot_geometry": "a sole of another length or position (contact shape, not mass)",
}


def _result(pb, log, verdict, ranking, Ynom, best_Y, res_nom, cols_nom, idl, untestable, t0, max_cycles, g) -> dict:
    lab = f"{ranking[0]['effect']} {ranking[0]['joint'] or ranking[0]['segment'] or ''}".strip() if ranking else ""
    return {
        "run": str(log.folder), "time_series": str(log.ts_file),
        "nominal_model": str(pb.sim.model_path),
        "replay": {k: getattr(log.cfg, k) for k in D.REPLAY_FIELDS} | {"duration_s": pb.duration},
        "cycles": {"period_s": log.period_s, "analysed": pb.n_cycles, "train": list(range(pb.n_train)),
                   "heldout": list(range(pb.n_train, pb.n_cycles)),
                   "fall_time_s": log.fall_time_s, "fall_margin_s": D.FALL_MARGIN_S if log.fall_time_s else None},
        "verdict": verdict,
        "ranking": ranking,
        "untestable": untestable,
        "noise_floor": {
            "per_kind_sigma": {k: float(np.median(pb.sigma[pb.kind == k])) for k in KINDS if (pb.kind == k).any()},
            "heldout_gap_floor": g["g_floor"], "angle_floor_rad": g["a_floor"], "energy_floor_J": g["e_floor"],
            "nominal_heldout_gap": g["gap_nom"],
            "nominal_gap_over_floor": g["gap_nom"] / g["g_floor"] if g["g_floor"] > 0 else None,
            "cycles_judged": "all (no held-out cycles)" if pb.short else "held-out",
            "method": "MAD of the residual from a 21-sample local cubic (Savitzky-Golay), per channel; "
                      "per 2 % bin mean divided by sqrt(samples per bin)"},
        "where": {"before": gap_shares(pb, Ynom, "nominal"),
                  "after": gap_shares(pb, best_Y, lab) if best_Y is not None else None},
        "energy": energy_block(pb, res_nom, cols_nom) | {"heldout_log_J": g["E_log"],
                                                         "heldout_sim_J": pb.energy(Ynom, g["part"])},
        "candidates": {eid: {"per": e.per, "params": [vars(p) for p in e.params], "signature": e.signature}
                       for eid, e in REGISTRY.items()},
        "not_modelled": NOT_IN_LIST,
        "notices": log.notices,
        "simulations": pb.sim.n_sims, "simulated_s": pb.sim.sim_s, "wall_s": time.perf_counter() - t0,
        "inverse_dynamics": idl,
        "train_gap": {"train_gap": g["g_tr"], "train_floor": g["g_floor_tr"], "significant": g["above_train"],
                      "heldout_significant": g["above"], "train_only": bool(g["above_train"] and not g["above"])},
        "thresholds": diagnosis_thresholds(max_cycles),
    }


def diagnosis_thresholds(max_cycles: int = MAX_CYCLES) -> dict:
    """Every threshold the verdict and the localisation use (docs/diagnosis_robot.md)."""
    return {"delta_bic": SIG_DBIC, "gap_closed": SIG_GAP_CLOSED, "above_floor": SIG_ABOVE_FLOOR,
            "explain_min_gap_closed": EXPLAIN_MIN, "distinct_from_nominal_factor": SIG_ABOVE_FLOOR, "id_chi2_min": RID.ID_CHI2_MIN,
            "id_check_mismatch_chi2_min": RID.ID_CHI2_MIN,
            "id_parent_share": RID.PARENT_SHARE, "id_parent_chi2_min": RID.PARENT_CHI2_MIN,
            "id_parent_corr_min": RID.PARENT_CORR_MIN, "id_sys_fraction": RID.SYS_FRACTION,
            "id_scatter_cycles_short_run": RID.SCATTER_CYCLES,
            "fall_margin_s": D.FALL_MARGIN_S, "min_cycles_for_ranking": D.MIN_CYCLES,
            "replay_hair_u": HAIR_U, "RES": RESOLUTION_FLOOR, "train_fraction": TRAIN_FRACTION, "max_cycles": max_cycles, "top_k_fitted": TOP_K}
