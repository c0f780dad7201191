"""Per-joint inverse-dynamics residuals: localisation that survives gait divergence.

A local effect (a spring at one knee, a shorter shank) shifts the whole gait, so the
log-minus-replay residual spreads over every joint. The measured motion itself needs no
re-simulation: run it through the nominal model (`mj_inverse`, contact, limits and friction
loss disabled) and compare the generalised force it needs at each joint with the actuator
torque the log records. Their difference is the torque the nominal model is missing, where
it acts.

Contact forces are not logged in full (normal force only, no tangential force or centre of
pressure), so a joint is only judged while its own leg is in swing: a joint's torque is the
dynamics of the bodies beyond it, and in swing none of those touches the ground, so the
ground reaction does not enter. Bins next to touchdown and lift-off are dropped (impacts
and the stance flag's 20 N threshold blur them).

Per joint: the residual's phase-aligned cycle average (2 % bins, swing bins only), its
standard error from the cycle-to-cycle scatter, chi2 = mean (bin mean / se)^2, the RMS of the
bin means in N m, and the residual's energy (the integral of residual torque x joint rate).
The localisation rule: the joint with the largest chi2 above ID_CHI2_MIN; if its parent joint
in the leg (ankle -> knee -> hip) carries a residual of at least PARENT_SHARE of its RMS (and
chi2 >= PARENT_CHI2_MIN), the
missing torque comes from a body between them (a segment: mass, length or shape), else
from the joint itself. A hip that leads with the knee below it at chi2 >= ID_CHI2_MIN and at least
PARENT_SHARE of the hip's RMS: the body below that knee.
"""
from __future__ import annotations

import warnings
from types import SimpleNamespace

import mujoco
import numpy as np
from scipy.signal import savgol_filter

from mckibben_biped.gaits import JOINTS

from . import run_folder as D

# One Savitzky-Golay window for every coordinate, base and joints alike. A joint's torque mixes
# the base's acceleration (the hip's, and the free torso pitch's) with the joints' own: filtered
# with different windows, the high-frequency part of one is left uncancelled by the other. Under
# the free pitch's balance (a 0.05 s natural period, robot/balance.py) that part is large: with
# the torso x at 0.10 s and the joints at 0.05 s the nominal replay's own swing residual was
# 17-33 N m RMS at the hips, 9-15 N m with the windows matched. The torso x's 1 mm noise costs
# less at 0.05 s than the mismatch did.
JOINT_WINDOW_S = 0.05
BASE_WINDOW_S = {"rootx": JOINT_WINDOW_S, "rootz": JOINT_WINDOW_S, "rooty": JOINT_WINDOW_S}
EDGE_BINS = 2
ID_CHI2_MIN = 9.0
SYS_FRACTION = 0.1          # of the replay's own residual, counted as uncertainty of the reference
SYS_FLOOR_MIN_NM = 0.02
PARENT_SHARE = 0.3
PARENT_CHI2_MIN = 4.0       # the parent's residual need only be 2 sigma: its scatter is larger (longer lever)
# ... or follow the child's over the cycle (|correlation| >= PARENT_CORR_MIN over the bins both
# are judged in): a body below the child joint (its mass, length or shape) loads both joints with
# one time course, of either sign (the parent carries the child's torque plus the force across the
# child joint times the lever between them, and the inertial coupling of the two); a torque local
# to the child joint (a spring, friction) is internal to the parent's subtree, and what the
# coupling leaks of it to the parent stays below PARENT_SHARE of the child's RMS (knee springs of
# 30-45 N m/rad in development runs: 0.06-0.09). The noise-level residuals of a nominal run are
# correlated too (-0.97 to -0.99), which is why the child must first pass ID_CHI2_MIN.
PARENT_CORR_MIN = 0.7
# A run that fell after one or two cycles has no cycle-to-cycle scatter of its own to judge a bin
# by (one cycle: none; two: a two-sample estimate), so every joint's chi2 was the ratio of its
# residual to SYS_FRACTION of the reference's (a fallen shank_l was placed at hip_r by chi2 3,090
# on 5 bins against knee_l's 132 on 13). For such a run a nominal replay of SCATTER_CYCLES cycles
# gives the scatter one cycle of a right model has per swing bin, through the same pipeline; a
# bin's standard error is then at least that scatter over sqrt(cycles judging it).
SCATTER_CYCLES = 6
PARENT = {"knee_r": "hip_r", "ankle_r": "knee_r", "knee_l": "hip_l", "ankle_l": "knee_l"}
SEGMENT_BELOW = {"hip_r": "thigh_r", "knee_r": "shank_r", "ankle_r": "foot_r",
                 "hip_l": "thigh_l", "knee_l": "shank_l", "ankle_l": "foot_l"}


def _deriv(x, dt, seconds, order):
    w = max(int(round(seconds / dt)) | 1, 7)
    return savgol_filter(x, w, 3, deriv=order, delta=dt, mode="interp")


def logged_root(m, cols: dict, pitch: bool = True) -> dict:
    """{root joint: (n,) logged values} of the boom's joints for model m: rootz from the torso's
    height (less the torso body's own offset, rootz's zero), rootx where the torso's horizontal
    position is logged, and with `pitch` the torso's pitch hinge where both the log and the
    model have it (free pitch, robot/balance.py: its angle moves every body below it and its
    acceleration enters every joint's torque; a log without it, a locked boom of an older run,
    had the torso held level)."""
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
    root = {"rootz": np.asarray(cols["torso.z_m"], dtype=float) - m.body_pos[torso, 2]}
    if "torso.x_m" in cols:
        root["rootx"] = np.asarray(cols["torso.x_m"], dtype=float)
    if pitch and "torso.pitch_rad" in cols and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rooty") >= 0:
        root["rooty"] = np.asarray(cols["torso.pitch_rad"], dtype=float)
    return root


def id_residuals(model_path, cols: dict, dt: float):
    """(n, 6) residual torque tau_ID - tau_logged per joint, and the joint rates."""
    m = mujoco.MjModel.from_xml_path(str(model_path))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT) \
        | int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    d = mujoco.MjData(m)
    n = cols["time_s"].size
    q = np.zeros((n, m.nq))
    qd = np.zeros((n, m.nv))
    qdd = np.zeros((n, m.nv))
    # the inverse dynamics needs the torso's horizontal position (its acceleration): a KeyError
    # here is a caller's bug, localise checks the columns first
    base = {"rootx": np.asarray(cols["torso.x_m"], dtype=float), **logged_root(m, cols)}
    for name, x in list(base.items()) + [(j, cols[f"{j}.angle_rad"]) for j in JOINTS]:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        qa, va = m.jnt_qposadr[jid], m.jnt_dofadr[jid]
        win = BASE_WINDOW_S.get(name, JOINT_WINDOW_S)
        q[:, qa] = _deriv(x, dt, win, 0) if name in BASE_WINDOW_S else x
        qd[:, va] = _deriv(x, dt, win, 1)
        qdd[:, va] = _deriv(x, dt, win, 2)
    dof = [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINTS]
    tau = np.zeros((n, len(JOINTS)))
    for k in range(n):
        d.qpos[:] = q[k]
        d.qvel[:] = qd[k]
        d.qacc[:] = qdd[k]
        mujoco.mj_inverse(m, d)
        tau[k] = d.qfrc_inverse[dof]
    logged = np.stack([cols[f"{j}.torque_Nm"] for j in JOINTS], axis=1)
    ba = [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, b)] for b in base]
    state = {"q": q[:, [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINTS]],
             "qd": qd[:, dof], "qdd": qdd[:, dof], "base_acc": qdd[:, ba]}
    return tau - logged, qd[:, dof], state


def _bin(x, log: D.RobotLog, n_cycles):
    """(cycles, bins) means of x over each 2 % bin of each cycle (NaN where a bin has no sample)."""
    x = np.asarray(x, dtype=float)
    t = log.cols["time_s"][: x.size]
    k = np.floor(t / log.period_s * D.N_BINS + 1e-9).astype(int)
    keep = k < n_cycles * D.N_BINS
    cnt = np.bincount(k[keep], minlength=n_cycles * D.N_BINS)[: n_cycles * D.N_BINS]
    tot = np.bincount(k[keep], x[keep], minlength=n_cycles * D.N_BINS)[: n_cycles * D.N_BINS]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    return out.reshape(n_cycles, D.N_BINS)


def _common_corr(a: dict, b: dict):
    """Correlation of two joints' cycle-averaged residuals over the bins both are judged in."""
    ia = dict(zip(a["bins"], a["residual_Nm"]))
    ib = dict(zip(b["bins"], b["residual_Nm"]))
    common = sorted(set(ia) & set(ib))
    if len(common) < 5:
        return None
    x, y = np.array([ia[i] for i in common]), np.array([ib[i] for i in common])
    return float(np.corrcoef(x, y)[0, 1]) if np.std(x) > 0 and np.std(y) > 0 else None


def _swing_bins(fz, log, n_cycles: int) -> np.ndarray:
    """(cycle, bin) True where the foot's normal force is under STANCE_FORCE_N for > 95 % of the bin."""
    with np.errstate(invalid="ignore"):
        return _bin((np.asarray(fz) < D.STANCE_FORCE_N).astype(float), log, n_cycles) > 0.95


def _eroded(M: np.ndarray) -> np.ndarray:
    """M less the bins within EDGE_BINS of a stance bin of the same cycle (swing's edges)."""
    kern = np.ones(2 * EDGE_BINS + 1)
    return M & np.array([np.convolve(row, kern, mode="same") >= kern.size - 1e-9 for row in M.astype(float)])


def replay_scatter(log: D.RobotLog, model_path, cols: dict, n_cycles: int) -> dict:
    """Per joint, (N_BINS,) cycle-to-cycle standard deviation of the swing residual of a nominal
    replay of n_cycles cycles (its own swing, its own bins; NaN where fewer than two cycles judge a
    bin): the scatter one cycle of a right model shows (SCATTER_CYCLES)."""
    n = min(cols["time_s"].size, int(round(n_cycles * log.period_s / log.dt)))
    c = {k: np.asarray(v)[:n] for k, v in cols.items()}
    res, _, _ = id_residuals(model_path, c, log.dt)
    rlog = SimpleNamespace(cols={"time_s": c["time_s"]}, period_s=log.period_s)   # what _bin reads
    swing = {leg: _eroded(_swing_bins(c[f"foot_{leg}.normal_force_N"], rlog, n_cycles)) for leg in ("r", "l")}
    out = {}
    for j, jn in enumerate(JOINTS):
        M = swing[D.leg_of(jn)]
        B = np.where(M, _bin(res[:, j], rlog, n_cycles), np.nan)
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN bins (stance): NaN
            sd = np.nanstd(B, axis=0, ddof=1)
        sd[M.sum(axis=0) < 2] = np.nan
        out[jn] = sd
    return out


def reference_residuals(model_path, ref_cols: dict, n: int, dt: float, cache: dict | None = None):
    """id_residuals of the first n samples of the nominal replay's columns, kept in `cache` (keyed by
    n): the log's localisation and every candidate's consistency check subtract the same reference,
    which only a candidate replay that fell early cuts to another length."""
    if cache is not None and n in cache:
        return cache[n]
    rc = {k: np.asarray(v)[:n] for k, v in ref_cols.items()}
    out = id_residuals(model_path, rc, dt)
    if cache is not None:
        cache[n] = out
    return out


def analysed_window(log: D.RobotLog, n_cycles: int) -> tuple:
    """(samples, columns cut to them) of the log's analysed window: its first n_cycles whole
    cycles, and for a run that fell, none of its collapse."""
    nwin = min(log.cols["time_s"].size, int(round(n_cycles * log.period_s / log.dt)))
    return nwin, {k: np.asarray(v)[:nwin] for k, v in log.cols.items()}


def missing_for_id(log: D.RobotLog) -> str | None:
    """Why the log's inverse dynamics cannot be judged (columns it lacks), or None."""
    if not all(f"{j}.torque_Nm" in log.cols for j in JOINTS) or "torso.z_m" not in log.cols:
        return "the log lacks <joint>.torque_Nm or torso.z_m"
    if not log.has_force:
        return "no foot normal forces: swing cannot be told from stance"
    return None


def log_residuals(log: D.RobotLog, model_path, n_cycles: int):
    """id_residuals of the log's analysed window (analysed_window), or None where the log cannot be
    judged (missing_for_id). A diagnosis computes it once and hands it to the swing localisation
    (localise) and the centre-of-pressure check (stance_kinematics.cop_check)."""
    if missing_for_id(log) is not None:
        return None
    return id_residuals(model_path, analysed_window(log, n_cycles)[1], log.dt)


def localise(log: D.RobotLog, model_path, n_cycles: int, ref_cols: dict | None = None,
             scatter: dict | None = None, ref_cache: dict | None = None, residuals=None) -> dict:
    """Per-joint swing inverse-dynamics residuals and where the missing torque lives.

    ref_cols: the nominal replay's columns. The same pipeline run on them gives what it leaves on
    a model that is right (derivative filters, the one-step offset between logged state and
    torque, ...: measured here at 3-5 N m RMS at hips and knees in swing, cause not pinned
    down), and that phase-aligned reference is subtracted bin by bin. ref_cache: a dict that keeps
    the reference's residuals between calls on the same ref_cols (reference_residuals).
    residuals: log_residuals of this log and n_cycles, where the caller has them (else computed)."""
    why = missing_for_id(log)
    if why is not None:
        return {"available": False, "reason": why}
    # the analysed window only: whole cycles, and for a run that fell, none of its collapse
    nwin, cols = analysed_window(log, n_cycles)
    res, rate, st = residuals if residuals is not None else id_residuals(model_path, cols, log.dt)
    ref = None
    if ref_cols is not None:
        n = min(ref_cols["time_s"].size, nwin)
        ref = reference_residuals(model_path, ref_cols, n, log.dt, ref_cache)[0]
        if ref.shape[0] < res.shape[0]:
            ref = np.pad(ref, ((0, res.shape[0] - ref.shape[0]), (0, 0)), mode="edge")
    per = {}
    for j, jn in enumerate(JOINTS):
        fz = cols[f"foot_{D.leg_of(jn)}.normal_force_N"]
        swing = (fz < D.STANCE_FORCE_N).astype(float)
        B = _bin(res[:, j], log, n_cycles)
        # swing judged per (cycle, bin): a gait that drifts in phase against the replay (a local
        # effect does that) still has bins where both are in swing, only not in every cycle
        M = _swing_bins(fz, log, n_cycles)
        Bref = None
        if ref is not None:   # swing in the replay too: a stance bin of the replay carries ground reaction
            fr = np.asarray(ref_cols[f"foot_{D.leg_of(jn)}.normal_force_N"])[:nwin]
            fr = np.pad(fr, (0, nwin - fr.size), mode="edge")
            M &= _swing_bins(fr, log, n_cycles)
            Bref = _bin(ref[:, j], log, n_cycles)
        M = _eroded(M)
        nb = M.sum(axis=0)
        ok = nb >= min(2, n_cycles)        # a bin counts where two cycles (one of a one-cycle run) judge it
        if ok.sum() < 3:
            per[jn] = {"swing_bins": int(ok.sum()), "chi2": None}
            continue
        mask = lambda X: np.where(M, X, np.nan)[:, ok]
        with np.errstate(invalid="ignore"):
            mu = np.nanmean(mask(B), axis=0)
            sys_floor = SYS_FLOOR_MIN_NM
            if Bref is not None:
                mref = np.nanmean(mask(Bref), axis=0)
                mu = mu - mref
                # the reference is taken at the same phase, not the same state: a share of it is uncertain
                sys_floor = max(SYS_FRACTION * float(np.sqrt(np.mean(mref ** 2))), SYS_FLOOR_MIN_NM)
            # the cycle-to-cycle scatter; a bin judged in one cycle only (a run that fell early) has
            # none to measure, and the reference's own uncertainty (sys_floor) is its whole error
            n_ok = nb[ok]
            sd = np.nanstd(mask(B), axis=0, ddof=1) if n_cycles >= 2 else np.zeros(int(ok.sum()))
            se = np.where(n_ok >= 2, np.nan_to_num(sd) / np.sqrt(np.maximum(n_ok, 1)), 0.0)
            if scatter is not None and n_cycles < D.MIN_CYCLES:
                # a run that fell early: no trustworthy scatter of its own (SCATTER_CYCLES)
                se = np.maximum(se, np.nan_to_num(scatter[jn][ok]) / np.sqrt(np.maximum(n_ok, 1)))
        se = np.sqrt(se ** 2 + sys_floor ** 2)
        e = float(np.sum(res[:, j] * rate[:, j] * (swing > 0)) * log.dt)
        with np.errstate(invalid="ignore"):
            qb = np.nanmean(mask(_bin(cols[f"{jn}.angle_rad"], log, n_cycles)), axis=0)
            qdb = np.nanmean(mask(_bin(rate[:, j], log, n_cycles)), axis=0)
            sgn = np.nanmean(mask(_bin(np.sign(rate[:, j]), log, n_cycles)), axis=0)
        # the residual read as a joint friction (tau_ID - tau_logged = -(f sign(qd) + dd qd) for a
        # friction loss f and damping dd above the model's): its least-squares f and dd, a direct
        # estimate the joint_friction fit starts from too
        A = -np.stack([sgn, qdb], axis=1)
        fr = np.linalg.lstsq(A, mu, rcond=None)[0] if np.all(np.isfinite(A)) else (np.nan, np.nan)
        ac = float(np.corrcoef(qb, mu)[0, 1]) if np.std(qb) > 0 and np.std(mu) > 0 else None
        rcr = float(np.corrcoef(qdb, mu)[0, 1]) if np.std(qdb) > 0 and np.std(mu) > 0 else None
        per[jn] = {"angle_corr": ac, "rate_corr": rcr,
                   "angle_slope_Nm_per_rad": float(np.polyfit(qb, mu, 1)[0]) if np.std(qb) > 0 else None,
                   "swing_bins": int(ok.sum()), "chi2": float(np.mean((mu / se) ** 2)),
                   "rms_Nm": float(np.sqrt(np.mean(mu ** 2))), "se_Nm": float(np.sqrt(np.mean(se ** 2))),
                   "mean_Nm": float(np.mean(mu)), "energy_J": e,
                   "bins": [int(i) for i in np.flatnonzero(ok)], "residual_Nm": [float(x) for x in mu],
                   "se_bins_Nm": [float(x) for x in se], "cycles_per_bin": [int(x) for x in n_ok],
                   "as_friction": {"frictionloss_Nm": float(fr[0]), "extra_damping_Nms": float(fr[1])}}
    scored = [(v["chi2"], jn) for jn, v in per.items() if v.get("chi2") is not None]
    out = {"available": True, "per_joint": per, "thresholds": {"chi2_min": ID_CHI2_MIN, "parent_share": PARENT_SHARE},
           "method": "mj_inverse of the logged motion (contact, limits, friction loss off) minus the logged "
                     "actuator torque, swing bins of each joint's leg, phase-aligned over cycles"}
    if not scored:
        return out | {"joint": None, "segment": None}
    chi, jn = max(scored)
    if chi < ID_CHI2_MIN:
        return out | {"joint": None, "segment": None, "note": "no joint's swing residual is above its scatter"}
    par = PARENT.get(jn)
    pv = per.get(par) if par else None
    if jn.startswith("hip"):
        # a hip leads: its own joint, or the thigh (the knee below carries nothing of a thigh effect)
        # unless the knee below carries the same missing torque too: a body below the knee loads the
        # hip with the longer lever, so the hip's residual is the larger, and the knee's is then a
        # large share of it (a shank_l 2.5-3 cm short that fell after one cycle: knee_l 1.0-1.4 N m
        # against hip_l 2.4), where a torque local to the hip leaks little into the knee (a 220 N m/rad
        # hip spring: 3 %). The same PARENT_SHARE, read from the child's side.
        ch = next((c for c, pp in PARENT.items() if pp == jn and c.startswith("knee")), None)
        cv = per.get(ch) if ch else None
        if cv and cv.get("chi2") is not None and cv["chi2"] >= ID_CHI2_MIN \
                and cv["rms_Nm"] >= PARENT_SHARE * per[jn]["rms_Nm"]:
            return out | {"joint": None, "segment": SEGMENT_BELOW[ch],
                          "note": f"{jn} leads and {ch} below it carries {cv['rms_Nm'] / per[jn]['rms_Nm']:.0%} of its "
                                  f"RMS (chi2 {cv['chi2']:.3g}): a body below {ch}"}
        return out | {"joint": jn, "segment": None}
    corr = _common_corr(per[jn], pv) if pv and pv.get("chi2") is not None else None
    out["parent_corr"] = corr
    if pv and pv.get("rms_Nm") is not None and pv["rms_Nm"] >= PARENT_SHARE * per[jn]["rms_Nm"] \
            and (pv["chi2"] >= PARENT_CHI2_MIN or (corr is not None and abs(corr) >= PARENT_CORR_MIN)):
        return out | {"joint": None, "segment": SEGMENT_BELOW[jn],
                      "note": f"{jn} and {par} both carry it (parent chi2 {pv['chi2']:.3g}, phase correlation "
                              f"{'n/a' if corr is None else f'{corr:+.2f}'}): a body below {jn}"}
    return out | {"joint": jn, "segment": None}


def consistency(log_id: dict, cand_id: dict) -> dict:
    """Does a fitted candidate's own replay, through the same pipeline, need the swing torque the log
    needs? Per joint, over the bins both judge: chi2 of the log's residual and of the log minus the
    candidate's (both against the log's per-bin standard error). A candidate that acts in swing (a
    joint's friction, a segment's mass) predicts a residual there; where that prediction is
    significant against the log's scatter (mismatch chi2 >= ID_CHI2_MIN) and further from the log
    than the nominal model is (mismatch above the log's own chi2 over those bins), the inverse
    dynamics contradicts the candidate. A candidate with no swing torque (contact, supply, lines)
    predicts nothing there, and is contradicted only if its replay's gait change leaves a residual
    the log does not have."""
    if not (log_id.get("available") and cand_id.get("available")):
        return {"checked": False, "contradicted": False, "reason": log_id.get("reason") or cand_id.get("reason")}
    per, worst = {}, None
    for jn, a in log_id["per_joint"].items():
        b = cand_id["per_joint"].get(jn) or {}
        if a.get("chi2") is None or b.get("chi2") is None:
            continue
        ia = {i: (x, s) for i, x, s in zip(a["bins"], a["residual_Nm"], a["se_bins_Nm"])}
        ib = dict(zip(b["bins"], b["residual_Nm"]))
        com = sorted(set(ia) & set(ib))
        if len(com) < 3:
            continue
        x = np.array([ia[i][0] for i in com])
        se = np.array([ia[i][1] for i in com])
        y = np.array([ib[i] for i in com])
        c_log, c_mis = float(np.mean((x / se) ** 2)), float(np.mean(((x - y) / se) ** 2))
        per[jn] = {"bins": len(com), "log_chi2": c_log, "mismatch_chi2": c_mis,
                   "log_rms_Nm": float(np.sqrt(np.mean(x ** 2))), "candidate_rms_Nm": float(np.sqrt(np.mean(y ** 2)))}
        if c_mis >= ID_CHI2_MIN and c_mis > c_log and (worst is None or c_mis > per[worst]["mismatch_chi2"]):
            worst = jn
    out = {"checked": bool(per), "contradicted": worst is not None, "per_joint": per}
    if worst is not None:
        w = per[worst]
        out["joint"] = worst
        out["reason"] = (f"its replay needs {w['candidate_rms_Nm']:.3g} N m RMS at {worst} in swing where the log needs "
                         f"{w['log_rms_Nm']:.3g} (mismatch chi2 {w['mismatch_chi2']:.3g} >= {ID_CHI2_MIN:g}, the "
                         f"nominal's {w['log_chi2']:.3g})")
    return out
