"""Stance kinematics: where the nominal model puts each foot's sole when it stands on the floor.

A run logs the whole planar pose (torso x, z and pitch, every joint angle), so the nominal MJCF's
forward kinematics of the logged pose says where its sole would be. While a foot carries weight,
the real sole is on the floor (a few mm of contact sinkage apart); the nominal sole's lowest
point is therefore at the floor too when the nominal geometry is right. What it is not:

- a thigh or shank shorter than the MJCF's puts the nominal foot lower by that length times the
  segment axis' vertical component, through the whole stance of that leg: a flat-foot offset
  of about the length error (a shank 2 cm short: the nominal sole 2 cm under the floor);
- a sole of another length or position (its box moved along the foot) leaves the flat-foot
  height alone but changes which corner touches while the foot rolls: at heel strike and at
  toe-off the nominal's lowest corner floats above or sinks below the floor;
- a softer or harder ground moves both feet the same way (the same contact on both soles), and
  an effect away from the feet moves none of them (the pose is what it is; a changed gait is
  still a gait on the floor).

So a change of one leg's geometry shows up in that foot's stance height profile and not in the
other's; a global contact effect shows in both alike. Both profiles are taken against the
nominal replay's own (the model's sinkage and the pipeline's own offsets cancel), as
phase-aligned cycle averages over the 2 % bins in which the log and the replay both stand on
that foot (normal force over STANCE_LOAD_FRACTION of the weight), with the standard error from
both profiles' cycle-to-cycle scatter. Nothing is re-simulated: one forward-kinematics pass over the log and one over the
nominal replay.
"""
from __future__ import annotations

import warnings

import mujoco
import numpy as np

from mckibben_biped.gaits import JOINTS

from mckibben_biped.actuators.errors import InputError

from . import run_folder as D
from .inverse_dynamics import _bin, analysed_window, id_residuals, logged_root, reference_residuals
from .scores import SIG_ABOVE_FLOOR

# Stance for this purpose: the foot carries a quarter of the robot's weight or more (a foot that
# just touches or just lifts carries the impact and the touch sensor's threshold, as in the
# inverse dynamics' swing mask).
STANCE_LOAD_FRACTION = 0.25
# A leg's geometry differs from the MJCF's (a length, a sole) when its foot's stance height
# profile against the nominal replay differs from the other foot's by more than this RMS over
# the stance bins both feet judge (after aligning the left foot half a cycle on), and by more
# than LEG_CHI2_MIN in units of the two profiles' standard errors. The chi2 weighs the difference
# against the replay scatter (the profiles' cycle-to-cycle standard errors: 0.05-0.14 mm per foot
# on the small benchmark's two no-effect runs with this code, 0.3-0.6 mm on the version-5
# development runs); the encoders' own share is far under it (1e-4 rad on a lever of at most about
# 1 m, the leg, the ankle's height and the half sole: about 0.1 mm per joint and sample, averaged
# over the ~22 samples of a 2 % bin). The 3 mm stands for contact sinkage, which needs no leg
# geometry to explain it: a softer or harder ground sinks both soles by 1-3 mm (a ground time
# constant 4x the nominal, development runs) but not exactly alike, the feet carrying different
# loads at the same phase (the small benchmark's ground-compliance case: 0.56 mm between the feet,
# at chi2 10, above LEG_CHI2_MIN). A length error that moves the sole by less is not read. The
# value predates these figures and was not set from the benchmark's drawn link errors.
LEG_ASYM_MIN_M = 0.003
LEG_CHI2_MIN = 9.0
# The flat-foot part of the difference (its mean over the stance bins) against its rolling part
# (the RMS about that mean): a length error moves the whole stance down, a sole change moves the
# heel-strike and toe-off ends in opposite directions. A mean over half the RMS is a length.
LENGTH_MEAN_SHARE = 0.5
# One foot's centre of pressure moved against the replay's, the other's not (cop_check): the larger
# foot's RMS departure at least COP_RATIO_MIN times the smaller's (the significance factor the gap
# rules use, scores.SIG_ABOVE_FLOOR), at least COP_MIN_M (5 % of the sole's 0.22 m), and the two
# feet's difference at chi2 >= LEG_CHI2_MIN against their cycle-to-cycle scatter. Neither the ratio
# nor the 10 mm separates the development runs on its own: the no-effect and ground-compliance runs
# departed 4-12 mm on both feet alike (some above 10 mm), the no-effect run's ratio was 3.6 and a
# knee_r backlash's 2.5; what they lack is a difference between the feet beyond their scatter
# (chi2 0.0 and 6.4, under 9). So the floor the rule stands on is that scatter (the replay's own,
# through the chi2), and COP_MIN_M is a share of the sole, not a measured floor: a lever moved by
# less is no contact change worth naming, whatever its significance.
COP_RATIO_MIN = SIG_ABOVE_FLOOR
COP_MIN_M = 0.010


def _id(m, kind, name: str, model_path) -> int:
    """The id of a named element the stance check needs; a user model without it is bad input
    (mj_name2id's -1 would read the last geom or body)."""
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        raise InputError("name", name, f"a {kind.name[6:].lower()} of that name in the model "
                         "(the stance check reads the feet's sole boxes and the legs' segments)", str(model_path))
    return i


def sole_heights(model_path, cols: dict, pitch: bool = True) -> dict:
    """{side: (n,) height of the lowest corner of the foot's sole box above the floor} of the
    nominal model at the logged pose, and {side: (n,) vertical component of the thigh's and the
    shank's axis} (the factor a length error moves the foot by). `pitch`: set the torso pitch from
    cols (the caller passes the same for the log and the replay, so that a log without pitch gives
    no one-sided bias). The torso's horizontal position, where logged, is set too; it moves no height."""
    m = mujoco.MjModel.from_xml_path(str(model_path))
    d = mujoco.MjData(m)
    n = cols["time_s"].size
    _id(m, mujoco.mjtObj.mjOBJ_BODY, "torso", model_path)
    base = logged_root(m, cols, pitch)
    adr = {name: m.jnt_qposadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, name, model_path)]
           for name in list(base) + list(JOINTS)}
    vals = {**base, **{j: np.asarray(cols[f"{j}.angle_rad"], dtype=float) for j in JOINTS}}
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    z_floor = float(m.geom_pos[floor, 2]) if floor >= 0 else 0.0
    geoms, corners, bodies = {}, {}, {}
    for s in "rl":
        g = _id(m, mujoco.mjtObj.mjOBJ_GEOM, f"foot_{s}_geom", model_path)
        hx, _, hz = m.geom_size[g]
        geoms[s] = g
        corners[s] = np.array([[sx * hx, 0.0, sz * hz] for sx in (-1, 1) for sz in (-1, 1)])
        bodies[s] = (_id(m, mujoco.mjtObj.mjOBJ_BODY, f"thigh_{s}", model_path),
                     _id(m, mujoco.mjtObj.mjOBJ_BODY, f"shank_{s}", model_path))
    h = {s: np.zeros(n) for s in "rl"}
    axis = {s: np.zeros((n, 2)) for s in "rl"}
    for k in range(n):
        for name, a in adr.items():
            d.qpos[a] = vals[name][k]
        mujoco.mj_kinematics(m, d)
        for s in "rl":
            g = geoms[s]
            R = d.geom_xmat[g].reshape(3, 3)
            z = d.geom_xpos[g][2] + corners[s] @ R[2]
            h[s][k] = float(z.min()) - z_floor
            # a body's local -z is its segment's axis (hip to knee, knee to ankle): its world z component
            axis[s][k] = [-d.xmat[b].reshape(3, 3)[2, 2] for b in bodies[s]]
    return {"height": h, "axis": axis}


def _profile(x, stance, log, n_cycles):
    """(cycles, bins) bin means of x where the foot stands the whole bin, NaN elsewhere."""
    with np.errstate(invalid="ignore"):
        st = _bin(stance.astype(float), log, n_cycles) > 0.999
    return np.where(st, _bin(x, log, n_cycles), np.nan)


def _dif_se(P, Pref):
    """Per bin, the log's cycle mean minus the replay's, its standard error from both cycle-to-cycle
    scatters (se^2 = var(P)/nP + var(Pref)/nPref; a bin the replay stands in once has none of its
    own), and the bins judged (>= 2 log cycles, a finite difference)."""
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        nb, nr = np.sum(np.isfinite(P), axis=0), np.sum(np.isfinite(Pref), axis=0)
        dif = np.nanmean(P, axis=0) - np.nanmean(Pref, axis=0)
        v = np.nan_to_num(np.nanvar(P, axis=0, ddof=1)) / np.maximum(nb, 1)
        vr = np.where(nr >= 2, np.nan_to_num(np.nanvar(Pref, axis=0, ddof=1)) / np.maximum(nr, 1), 0.0)
    ok = (nb >= 2) & np.isfinite(dif)
    return dif, np.where(ok, np.sqrt(v + vr), np.nan), ok


def _windows(log: D.RobotLog, n_cycles: int, ref_cols: dict) -> tuple:
    """(samples, the log's columns, the replay's samples, the replay's columns) over the analysed
    window (inverse_dynamics.analysed_window); a replay that fell early is the shorter."""
    nwin, cols = analysed_window(log, n_cycles)
    n_ref = min(ref_cols["time_s"].size, nwin)
    return nwin, cols, n_ref, {k: np.asarray(v)[:n_ref] for k, v in ref_cols.items()}


def _padded(x, nwin: int) -> np.ndarray:
    """A replay's series held at its last value up to the log's window (a replay that fell early)."""
    x = np.asarray(x)
    return np.pad(x, (0, nwin - x.shape[0]), mode="edge")


def _profile_stats(dif, se, ok) -> dict:
    """One foot's log-minus-replay profile over the bins it judges: mean, RMS and standard error."""
    return {"mean_m": float(np.mean(dif[ok])), "rms_m": float(np.sqrt(np.mean(dif[ok] ** 2))),
            "se_m": float(np.sqrt(np.mean(se[ok] ** 2)))}


def _feet_asymmetry(prof: dict) -> dict:
    """The right foot's profile difference against the left's half a cycle on (the left foot's
    stance is the right's half a cycle later: the gait's symmetry), over the bins both judge:
    {"shared_bins"}, and with three or more of them "asymmetry_rms_m" (the RMS of the two feet's
    difference) and "chi2" (its mean square in units of both profiles' standard errors).
    prof: {side: (difference, standard error, judged) per bin} (_dif_se)."""
    dr, sr, okr = prof["r"]
    dl, sl, okl = (np.roll(x, -(D.N_BINS // 2)) for x in prof["l"])
    both = okr & okl
    if both.sum() < 3:
        return {"shared_bins": int(both.sum())}
    a = dr[both] - dl[both]
    chi2 = float(np.mean(a ** 2 / np.maximum(sr[both] ** 2 + sl[both] ** 2, 1e-12)))
    return {"asymmetry_rms_m": float(np.sqrt(np.mean(a ** 2))), "chi2": chi2, "shared_bins": int(both.sum())}


def _departs_more(per: dict) -> str:
    """The foot whose own profile departs more from the replay's (the larger RMS; the right on a tie)."""
    return "r" if per["r"]["rms_m"] >= per["l"]["rms_m"] else "l"


def stance_check(log: D.RobotLog, model_path, n_cycles: int, ref_cols: dict, weight_N: float) -> dict:
    """Per foot, the stance height profile of the log against the nominal replay's, and whether one
    leg's geometry differs from the MJCF's (LEG_ASYM_MIN_M, LEG_CHI2_MIN): {"available", "per_foot",
    "asymmetry_rms_m", "chi2", "leg": "r" | "l" | None, "form": "length" | "sole" | None,
    "segment": the segment it points to}."""
    if not log.has_force or "torso.z_m" not in log.cols:
        return {"available": False, "reason": "no foot normal forces or no torso height in the log"}
    nwin, cols, n_ref, rc = _windows(log, n_cycles, ref_cols)
    # the torso pitch in both forward-kinematics passes or in neither (the replay always logs it)
    pitch = "torso.pitch_rad" in cols and "torso.pitch_rad" in rc
    got, ref = sole_heights(model_path, cols, pitch), sole_heights(model_path, rc, pitch)
    load = STANCE_LOAD_FRACTION * weight_N
    per, prof = {}, {}
    for s in "rl":
        st = _stance_mask(cols, s, load) & _padded(_stance_mask(rc, s, load), nwin)
        P = _profile(got["height"][s], st, log, n_cycles)
        Pref = _profile(_padded(ref["height"][s], nwin), st, log, n_cycles)
        dif, se, ok = _dif_se(P, Pref)
        prof[s] = (dif, se, ok)
        if ok.sum() >= 3:
            per[s] = {"stance_bins": int(ok.sum()), **_profile_stats(dif, se, ok),
                      "bins": [int(i) for i in np.flatnonzero(ok)], "height_dif_m": [float(x) for x in dif[ok]]}
        else:
            per[s] = {"stance_bins": int(ok.sum())}
    out = {"available": True, "per_foot": per, "leg": None, "form": None, "segment": None,
           "thresholds": {"asym_min_m": LEG_ASYM_MIN_M, "chi2_min": LEG_CHI2_MIN, "length_mean_share": LENGTH_MEAN_SHARE,
                          "stance_load_fraction": STANCE_LOAD_FRACTION},
           "method": "forward kinematics of the logged pose on the nominal MJCF: the lowest corner of each sole "
                     "box, stance bins (normal force over a quarter of the weight in the log and the nominal "
                     "replay), log minus replay, phase-aligned; the left foot half a cycle on"}
    asym = _feet_asymmetry(prof)
    if "chi2" not in asym:
        out.update({"available": False, "reason": f"the two feet share {asym['shared_bins']} stance bins (>= 3 needed)"})
        return out
    out.update(asym)
    if asym["asymmetry_rms_m"] < LEG_ASYM_MIN_M or asym["chi2"] < LEG_CHI2_MIN:
        return out
    leg = _departs_more(per)
    e = per[leg]
    x = np.array(e["height_dif_m"])
    roll = float(np.sqrt(np.mean((x - x.mean()) ** 2)))
    # a shorter segment puts the nominal sole under the floor, a longer one above it: the magnitude
    form = "length" if abs(e["mean_m"]) > LENGTH_MEAN_SHARE * roll else "sole"
    seg = f"foot_{leg}"
    if form == "length":
        # thigh or shank: the flat-foot offset against each segment's axis (regressed on both)
        ok = prof[leg][2]
        seg = _longer_segment(got["axis"][leg], _stance_mask(cols, leg, load), log, n_cycles, ok, prof[leg][0], leg)
    out.update({"leg": leg, "form": form, "segment": seg})
    return out


def _stance_mask(cols, leg, load):
    """Samples in which that foot carries more than `load` N."""
    return np.asarray(cols[f"foot_{leg}.normal_force_N"]) > load


def _longer_segment(axis, stance, log, n_cycles, ok, dif, leg) -> str:
    """Which segment's length the flat-foot offset is: the height error is -dl * (the segment axis'
    vertical component), so the offset is regressed on the thigh's and the shank's axis over the
    stance bins; the segment with the larger length error."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        A = np.stack([np.nanmean(_profile(axis[:, i], stance, log, n_cycles), axis=0)[ok] for i in (0, 1)], axis=1)
    y = np.asarray(dif)[ok]
    if not np.all(np.isfinite(A)) or np.linalg.matrix_rank(A) < 2:
        return f"shank_{leg}"
    coef = np.linalg.lstsq(A, y, rcond=None)[0]
    return (f"thigh_{leg}", f"shank_{leg}")[int(abs(coef[1]) >= abs(coef[0]))]


def cop_check(log: D.RobotLog, model_path, n_cycles: int, ref_cols: dict, weight_N: float,
              ref_cache: dict | None = None, residuals=None) -> dict:
    """Per foot, where under the ankle the ground pushes while the foot stands: the moment the
    ground reaction exerts about the ankle (the stance ankle's inverse-dynamics residual, contact
    off: tau_ID - tau_logged) over the logged normal force, a centre-of-pressure lever in m, log
    against the nominal replay, phase-aligned (the tangential force's lever, the ankle's 6 cm
    height, is left out: it enters the log and the replay alike). A sole moved or resized under one
    foot moves that foot's lever; a ground of other stiffness or friction moves both alike.
    residuals: the log's inverse dynamics (inverse_dynamics.log_residuals), where the caller has it."""
    if not log.has_force or "torso.z_m" not in log.cols or not all(f"{j}.torque_Nm" in log.cols for j in JOINTS):
        return {"available": False, "reason": "no foot normal forces, torso height or joint torques in the log"}
    nwin, cols, n_ref, rc = _windows(log, n_cycles, ref_cols)
    r_log = (residuals if residuals is not None else id_residuals(model_path, cols, log.dt))[0]
    r_ref = reference_residuals(model_path, ref_cols, n_ref, log.dt, ref_cache)[0]
    load = STANCE_LOAD_FRACTION * weight_N
    prof = {}
    per = {}
    for s in "rl":
        j = JOINTS.index(f"ankle_{s}")
        f_log = np.asarray(cols[f"foot_{s}.normal_force_N"], dtype=float)
        f_ref = _padded(np.asarray(rc[f"foot_{s}.normal_force_N"], dtype=float), nwin)
        st = _stance_mask(cols, s, load) & _padded(_stance_mask(rc, s, load), nwin)
        x_log = r_log[:, j] / np.maximum(f_log, load)
        x_ref = _padded(r_ref[:, j], nwin) / np.maximum(f_ref, load)
        P, Pref = _profile(x_log, st, log, n_cycles), _profile(x_ref, st, log, n_cycles)
        dif, se, ok = _dif_se(P, Pref)
        prof[s] = (dif, se, ok)
        per[s] = {"stance_bins": int(ok.sum())}
        if ok.sum() >= 3:
            per[s].update(_profile_stats(dif, se, ok))
    asym = _feet_asymmetry(prof)
    out = {"available": bool("chi2" in asym and all("rms_m" in e for e in per.values())), "per_foot": per,
           "leg": None, "segment": None,
           "thresholds": {"ratio_min": COP_RATIO_MIN, "rms_min_m": COP_MIN_M, "chi2_min": LEG_CHI2_MIN}}
    if not out["available"]:
        return out
    out.update(asym)
    big = _departs_more(per)
    small = "l" if big == "r" else "r"
    ratio = per[big]["rms_m"] / max(per[small]["rms_m"], 1e-12)
    out["ratio"] = ratio
    if ratio >= COP_RATIO_MIN and per[big]["rms_m"] >= COP_MIN_M and asym["chi2"] >= LEG_CHI2_MIN:
        out.update({"leg": big, "segment": f"foot_{big}"})
    return out


def contact_check(log: D.RobotLog, model_path, n_cycles: int, ref_cols: dict, weight_N: float,
                  ref_cache: dict | None = None, residuals=None) -> dict:
    """Both stance checks: {"heights": stance_check, "centre_of_pressure": cop_check, "length": the
    segment whose length differs (or None), "one_sided_contact": the foot whose contact alone
    changed (or None)}. A length error contradicts every candidate (none of them changes the
    kinematics); a one-sided contact change contradicts the global candidates (ground, supply,
    lines, calibration act on both legs alike). residuals: the log's inverse dynamics
    (inverse_dynamics.log_residuals), where the caller has it."""
    h = stance_check(log, model_path, n_cycles, ref_cols, weight_N)
    c = cop_check(log, model_path, n_cycles, ref_cols, weight_N, ref_cache, residuals)
    length = h["segment"] if h.get("available") and h.get("form") == "length" else None
    sole = (h["segment"] if h.get("available") and h.get("form") == "sole" else None) or \
        (c["segment"] if c.get("available") else None)
    return {"heights": h, "centre_of_pressure": c, "length": length, "one_sided_contact": None if length else sole}
