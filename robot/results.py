"""Views of one run: named time-series columns and the summary. Reads RunResult only."""
from __future__ import annotations

import numpy as np

from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot import layout as L, validity
from mckibben_biped.robot.run import RunResult, totals

G = 9.81


def actuator_labels(res: RunResult) -> list[tuple[int, str]]:
    """(actuator id, '<joint>.<flexor|extensor|cylinder>') for the scheme in use."""
    return labels_for(res.robot, res.config.actuation)


def labels_for(r, actuation: str) -> list[tuple[int, str]]:
    """actuator_labels before a run exists: from the robot model and the scheme."""
    if actuation == "cylinder":
        return [(int(r.cylinder_act[j]), f"{jn}.cylinder") for j, jn in enumerate(JOINTS)]
    return [(int(r.muscle_act[j, s]), f"{jn}.{side}") for j, jn in enumerate(JOINTS)
            for s, side in enumerate(("flexor", "extensor"))]


def timeseries(res: RunResult) -> dict:
    """Columns named <thing>.<signal>_<unit> (CONVENTIONS.md), one row per step."""
    lg = res.log
    cols = {"time_s": lg[:, L.L_TIME], "torso.x_m": lg[:, L.L_X], "torso.z_m": lg[:, L.L_Z] + 0.90}
    c = L.l_touch(res.robot.model.nu)
    cols["foot_r.normal_force_N"] = lg[:, c]
    cols["foot_l.normal_force_N"] = lg[:, c + 1]
    labels = actuator_labels(res)
    for j, jn in enumerate(JOINTS):
        cols[f"{jn}.angle_rad"] = lg[:, L.L_Q + j]
        cols[f"{jn}.ref_angle_rad"] = lg[:, L.L_QREF + j]
        cols[f"{jn}.velocity_rad_s"] = lg[:, L.L_QD + j]
        cols[f"{jn}.ref_velocity_rad_s"] = lg[:, L.L_QDREF + j]
        cols[f"{jn}.torque_demand_Nm"] = lg[:, L.L_TAU_DEM + j]
        cols[f"{jn}.torque_Nm"] = lg[:, L.L_TAU + j]
        mine = [a for a, name in labels if name.startswith(jn + ".")]
        for sig, field in (("supply_power_W", L.LA_SUPPLY), ("throttling_power_W", L.LA_THROTTLING),
                           ("mechanical_power_W", L.LA_MECH)):
            cols[f"{jn}.{sig}"] = sum(lg[:, L.L_ACT0 + a * L.L_ACT_STRIDE + field] for a in mine)
    for a, name in labels:
        for f, sig in enumerate(L.LA_NAMES):
            cols[f"{name}.{sig}"] = lg[:, L.L_ACT0 + a * L.L_ACT_STRIDE + f]
    return cols


def distance(res: RunResult) -> float:
    return float(res.log[-1, L.L_X] - res.log[0, L.L_X]) if len(res.log) else 0.0


def tracking_rms(res: RunResult) -> dict:
    e = res.log[:, L.L_Q:L.L_Q + 6] - res.log[:, L.L_QREF:L.L_QREF + 6]
    return {jn: float(np.sqrt(np.mean(e[:, j] ** 2))) for j, jn in enumerate(JOINTS)}


def summary(res: RunResult) -> dict:
    """Totals, distance, mass, COT, fall flag: also one scheme's entry in `compare --json`."""
    t = totals(res)
    o = t["overall"]
    d = distance(res)
    mgd = res.robot.mass_kg * G * d
    # a run that went nowhere or backwards has no cost of transport (None), never inf
    cot = o["supply"] / mgd if d > 0 else None
    return {
        "actuation": res.config.actuation,
        "fibers": 1 if res.config.actuation == "single" else (None if res.config.actuation == "cylinder"
                                                              else int(res.config.fibers)),
        "distance_m": d,
        "duration_s": float(res.log[-1, L.L_TIME] + res.dt) if len(res.log) else 0.0,
        "fell": bool(res.fell),
        "fall_time_s": res.fall_time_s,
        "mass_kg": res.robot.mass_kg,
        "supply_J": o["supply"],
        "throttling_J": o["throttling"],
        "delivered_J": o["delivered"],
        "mechanical_positive_J": o["mechanical_positive"],
        "mechanical_negative_J": o["mechanical_negative"],
        "returned_J": o["returned"],
        "throttling_share": o["throttling"] / o["supply"] if o["supply"] > 0 else 0.0,
        "cot": cot,
        "mechanical_cot": o["mechanical_positive"] / mgd if d > 0 else None,
        "ledger_closure_rel": o["ledger_closure_rel"],
        "per_joint": {jn: {f"{k}_J" if k != "ledger_closure_rel" else k: v for k, v in pj.items()}
                      for jn, pj in t["per_joint"].items()},
        "tracking_rms_rad": tracking_rms(res),
        "wall_s": res.wall_s,
        "realtime_factor": (float(len(res.log) * res.dt) / res.wall_s) if res.wall_s > 0 else None,
        **validity.metrics(res, d),   # did it walk the gait: robot/validity.py
    }
