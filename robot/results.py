"""Views of one run: named time-series columns and the summary. Reads RunResult only."""
from __future__ import annotations

import numpy as np

from mckibben_biped.actuators import bundle as B, supply as SUP
from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot import layout as L, validity
from mckibben_biped.robot.run import RunResult, is_cylinder, totals

G = 9.81


def actuator_labels(res: RunResult) -> list[tuple[int, str]]:
    """(actuator id, '<joint>.<flexor|extensor|cylinder>') for the scheme in use."""
    return labels_for(res.robot, res.config.actuation)


def labels_for(r, actuation: str) -> list[tuple[int, str]]:
    """actuator_labels before a run exists: from the robot model and the scheme."""
    if is_cylinder(actuation):
        return [(int(r.cylinder_act[j]), f"{jn}.cylinder") for j, jn in enumerate(JOINTS)]
    return [(int(r.muscle_act[j, s]), f"{jn}.{side}") for j, jn in enumerate(JOINTS)
            for s, side in enumerate(("flexor", "extensor"))]


def series_columns(robot, actuation: str) -> dict:
    """{series name: log columns (a tuple, summed when longer than one)} of every per-joint
    and per-actuator series, before a run exists. The names are timeseries()'s:
    `<joint>.angle_rad`, `<joint>.supply_power_W` (summed over the joint's actuators),
    `<joint>.<flexor|extensor|cylinder>.pressure_Pa`, ..."""
    labels = labels_for(robot, actuation)
    out = {}
    for j, jn in enumerate(JOINTS):
        for sig, col in (("angle_rad", L.L_Q), ("ref_angle_rad", L.L_QREF), ("velocity_rad_s", L.L_QD),
                         ("ref_velocity_rad_s", L.L_QDREF), ("torque_demand_Nm", L.L_TAU_DEM),
                         ("torque_Nm", L.L_TAU)):
            out[f"{jn}.{sig}"] = (col + j,)
        mine = [a for a, name in labels if name.startswith(jn + ".")]
        for sig in JOINT_POWER_SIGNALS:
            f = L.LA_NAMES.index(sig)
            out[f"{jn}.{sig}"] = tuple(L.L_ACT0 + a * L.L_ACT_STRIDE + f for a in mine)
    for a, name in labels:
        for f, sig in enumerate(L.LA_NAMES):
            out[f"{name}.{sig}"] = (L.L_ACT0 + a * L.L_ACT_STRIDE + f,)
    return out


# the per-actuator power signals also given per joint (summed over the joint's actuators)
JOINT_POWER_SIGNALS = ("supply_power_W", "throttling_power_W", "meter_in_power_W", "meter_out_power_W",
                       "fiber_loss_power_W", "mechanical_power_W")


def read(log: np.ndarray, cols: tuple) -> np.ndarray:
    """One series from its series_columns() entry: the column, or the sum of several."""
    if len(cols) == 1:
        return log[:, cols[0]]
    return log[:, list(cols)].sum(axis=1) if cols else np.zeros(len(log))


def pressures_Pa(log: np.ndarray, robot, actuation: str) -> np.ndarray:
    """(rows, actuators): each actuator's pressure, in labels_for order."""
    return log[:, [L.L_ACT0 + a * L.L_ACT_STRIDE + L.LA_PRESSURE for a, _ in labels_for(robot, actuation)]]


def time_s(log: np.ndarray) -> np.ndarray:
    return log[:, L.L_TIME]


def torso_x_m(log: np.ndarray) -> np.ndarray:
    return log[:, L.L_X]


def torso_z_m(log: np.ndarray, robot) -> np.ndarray:
    """Height of the torso origin (the hips) above the floor: the slide joint's value plus
    where the MJCF puts the torso."""
    return log[:, L.L_Z] + robot.torso_rest_z_m


def body_poses(log: np.ndarray, nact: int, nbody: int) -> np.ndarray:
    """(rows, nbody - 1, 7): xpos (3) and xquat (4, wxyz) of bodies 1 .. nbody-1, as MuJoCo
    computed them in the step (the world body is not logged)."""
    c0 = L.l_pose(nact)
    return log[:, c0:c0 + (nbody - 1) * L.POSE_STRIDE].reshape(len(log), nbody - 1, L.POSE_STRIDE)


def foot_normal_forces_N(log: np.ndarray, nact: int) -> np.ndarray:
    """(rows, 2): the right and left feet's touch sensors (normal contact force summed over
    each sole), as logged by the step one step late."""
    c = L.l_touch(nact)
    return log[:, c:c + 2]


RUNNING_LEDGER = ("supply", "throttling", "delivered", "mechanical_positive")


def running_ledger_J(log: np.ndarray, nact: int, nbody: int) -> dict:
    """The ledger so far (J) at every logged step, over all actuators: the same accumulators
    the run's totals come from."""
    c = L.l_ledger(nact, nbody)
    return {n: log[:, c + i] for i, n in enumerate(RUNNING_LEDGER)}


def timeseries(res: RunResult) -> dict:
    """Columns named <thing>.<signal>_<unit> (CONVENTIONS.md), one row per step."""
    lg = res.log
    nact, nbody = res.robot.nact, res.robot.model.nbody
    cols = {"time_s": time_s(lg), "torso.x_m": torso_x_m(lg), "torso.z_m": torso_z_m(lg, res.robot)}
    b = L.l_balance(nact, nbody)
    cols["torso.pitch_rad"] = lg[:, b + L.LB_PITCH]
    cols["torso.pitch_rate_rad_s"] = lg[:, b + L.LB_PITCH_RATE]
    cols["torso.boom_moment_Nm"] = lg[:, b + L.LB_BOOM]
    feet = foot_normal_forces_N(lg, nact)
    cols["foot_r.normal_force_N"] = feet[:, 0]
    cols["foot_l.normal_force_N"] = feet[:, 1]
    for name, c in series_columns(res.robot, res.config.actuation).items():
        cols[name] = read(lg, c)
    return cols


def distance(res: RunResult) -> float:
    x = torso_x_m(res.log)
    return float(x[-1] - x[0]) if len(x) else 0.0


def tracking_rms(res: RunResult) -> dict:
    e = res.log[:, L.L_Q:L.L_Q + 6] - res.log[:, L.L_QREF:L.L_QREF + 6]
    return {jn: float(np.sqrt(np.mean(e[:, j] ** 2))) for j, jn in enumerate(JOINTS)}


def recruitment(res: RunResult) -> dict:
    """Valve switching of the bundles: changes of the active-fiber count per second (mean
    over the 12 muscles, and the largest) and the shortest time a level (or, with prompt
    recruitment, one on/off valve) was held."""
    if is_cylinder(res.config.actuation):
        return {"recruitment_switches_per_s": 0.0, "recruitment_switches_per_s_max": 0.0, "min_dwell_s": None,
                "switch_time_s": None, "min_dwell_command_s": None}
    sb = res.recruitment
    t = float(res.meta.get("stepped_s", len(res.log) * res.dt))
    per_s = sb[:, B.BS_SWITCHES] / t if t > 0 else np.zeros(len(sb))
    two = sb[:, B.BS_MIN_DWELL] < 1e299   # a valve that moved twice (bundle.BS_MIN_DWELL)
    return {"recruitment_switches_per_s": float(per_s.mean()),
            "recruitment_switches_per_s_max": float(per_s.max()),
            "min_dwell_s": float(sb[two, B.BS_MIN_DWELL].min()) if two.any() else None,
            "switch_time_s": res.config.switch_time_s, "min_dwell_command_s": res.config.min_dwell_s}


def mujoco_energy(res: RunResult, o: dict) -> dict:
    """How the actuators' work splits into the change of MuJoCo's kinetic + potential energy
    and what contacts, joint damping and friction dissipated.

    actuator_work_J is the handed-over qfrc_applied x the qvel the fluid side computed it at
    (tau_k qvel_k dt, mechanical_applied); integrated_work_J the same force x the qvel MuJoCo
    moved the joint by (tau_k qvel_{k+1} dt, mechanical_integrated, = tau . delta q along
    MuJoCo's path). Neither is what the body's energy takes: MuJoCo's velocity update,
    M (qvel_{k+1} - qvel_k) = f dt, changes the kinetic energy by f (qvel_k + qvel_{k+1}) / 2 dt,
    so a force's share of it is the midpoint of the two (tests/robot/test_coupling_midpoint.py
    shows it on one hinge). dissipated_J = actuator_work_J - delta(kinetic + potential) keeps
    its historical basis (the fluid side's work); dissipated_midpoint_J is the same on the
    midpoint basis, (actuator_work_J + integrated_work_J) / 2 - delta(kinetic + potential), the
    physically right one: it is larger by half the coupling gap. Both also carry the position
    update's error on gravity's and the contacts' work, as any discrete energy balance does."""
    e0, e1 = res.meta["energy_start_J"], res.meta["energy_end_J"]
    dk, dp = e1["kinetic"] - e0["kinetic"], e1["potential"] - e0["potential"]
    mid = 0.5 * (o["mechanical_applied"] + o["mechanical_integrated"])
    return {"actuator_work_J": o["mechanical_applied"], "delta_kinetic_J": dk, "delta_potential_J": dp,
            "dissipated_J": o["mechanical_applied"] - dk - dp, "integrated_work_J": o["mechanical_integrated"],
            "dissipated_midpoint_J": mid - dk - dp}


def coupling_gap(o: dict) -> dict:
    """The explicit coupling's gap (J): the work along MuJoCo's path with the handed-over
    forces (tau_k qvel_{k+1} dt, = tau . delta q) less the work the fluid side was charged for
    at the velocity it saw (tau_k qvel_k dt, = delivered - fiber_loss): sum tau_k (qvel_{k+1} -
    qvel_k) dt, first order in dt. It is not all energy the body got: the body's kinetic
    energy takes the midpoint of the two works (mujoco_energy), so the energy the coupling
    makes for the body beyond what the supply paid for is half the gap, exactly by that
    algebra; the other half is the position update's own excess of tau . delta q over the
    midpoint. Also as a share of the supply energy."""
    gap = o["mechanical_integrated"] - o["mechanical_applied"]
    return {"coupling_gap_J": gap, "coupling_gap_supply_share": gap / o["supply"] if o["supply"] > 0 else None}


def lengthening(res: RunResult) -> dict:
    """Per muscle (or cylinder), summed over the lengthening samples: the fluid energy it
    pushed out and the mechanical work put into it. The second law needs out <= in."""
    out = {}
    for a, name in actuator_labels(res):
        fo, mi = res.acc[a, L.ACC_NAMES.index("lengthening_fluid_out")], res.acc[a, L.ACC_NAMES.index(
            "lengthening_mechanical_in")]
        out[name] = {"fluid_out_J": float(fo), "mechanical_in_J": float(mi)}
    return out


LOSS_TERMS = ("meter_in_throttling", "meter_out_throttling", "fiber_loss", "switching_loss", "refill", "returned")


def summary(res: RunResult) -> dict:
    """Totals, distance, mass, COT, fall flag: also one scheme's entry in `compare --json`."""
    t = totals(res)
    o = t["overall"]
    d = distance(res)
    mgd = res.robot.mass_kg * G * d
    # a run that went nowhere or backwards has no cost of transport (None), never inf
    cot = o["supply"] / mgd if d > 0 else None
    act = res.config.actuation
    leng = lengthening(res)
    out = {
        "actuation": act,
        "fibers": 1 if act == "single" else (None if is_cylinder(act) else int(res.config.fibers)),
        "distance_m": d,
        "duration_s": float(res.log[-1, L.L_TIME] + res.dt) if len(res.log) else 0.0,
        "fell": bool(res.fell),
        "fall_time_s": res.fall_time_s,
        "mass_kg": res.robot.mass_kg,
        "supply_J": o["supply"],
        "throttling_J": o["throttling"],
        **{f"{k}_J": o[k] for k in LOSS_TERMS},
        "compression_J": o["compression"],
        "charge_J": o["charge"],
        "delivered_J": o["delivered"],
        "mechanical_positive_J": o["mechanical_positive"],
        "mechanical_negative_J": o["mechanical_negative"],
        "mechanical_applied_J": o["mechanical_applied"],
        "mechanical_integrated_J": o["mechanical_integrated"],
        **coupling_gap(o),
        "throttling_share": o["throttling"] / o["supply"] if o["supply"] > 0 else 0.0,
        "meter_in_share": o["meter_in_throttling"] / o["supply"] if o["supply"] > 0 else 0.0,
        "cot": cot,
        "mechanical_cot": o["mechanical_positive"] / mgd if d > 0 else None,
        "ledger_closure_rel": o["ledger_closure_rel"],
        "mechanical_closure_rel": o["mechanical_closure_rel"],
        **recruitment(res),
        "second_law_lengthening_ok": all(v["fluid_out_J"] <= v["mechanical_in_J"] * (1 + 1e-9) + 1e-9
                                         for v in leng.values()),
        "lengthening": leng,
        "mujoco_energy": mujoco_energy(res, o),
        "circuit": {"supply_Pa": res.config.supply().supply_Pa, "tank_Pa": res.config.tank_Pa,
                    "bulk_modulus_Pa": res.config.bulk_modulus_Pa, "valve_tau_s": res.config.valve_tau_s},
        "per_joint": {jn: {f"{k}_J" if not k.endswith("_rel") else k: v for k, v in pj.items()}
                      for jn, pj in t["per_joint"].items()},
        "tracking_rms_rad": tracking_rms(res),
        "wall_s": res.wall_s,
        "realtime_factor": (float(len(res.log) * res.dt) / res.wall_s) if res.wall_s > 0 else None,
        **validity.metrics(res, d),   # did it walk the gait: robot/validity.py
    }
    out["circuit"]["supply_kind"] = res.config.supply_kind
    if "pump" in res.meta:
        # the pump node (actuators/supply.py): its shaft energy is what the run cost; supply_J
        # above is what the actuators drew from the node, its to_actuators term
        pump = {f"{k}_J" if k in ("pump_shaft", "pump_loss", "relief_loss", "stored", "to_actuators") else k: v
                for k, v in res.meta["pump"].items()}
        # the run's whole draw: the pump's shaft and the charge pump's that holds the return
        # line, both charged by the same rule, p Q / efficiency (actuators/supply.py)
        pump["charge_shaft_J"] = SUP.charge_shaft_J(o["charge"], res.config.pump())
        pump["drawn_J"] = pump["pump_shaft_J"] + pump["charge_shaft_J"]
        pump["cot"] = pump["drawn_J"] / mgd if d > 0 else None
        out["pump"] = pump
    return out
