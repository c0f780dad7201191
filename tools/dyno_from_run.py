"""A joint's force-stroke requirement taken from a walking run, replayed on the dynamometer.

The paper's step 2 and 3: measure each joint's actuator force (load cells in line with the
cylinders) and displacement (encoders) on the walking robot, then prescribe that profile to
a single muscle and to an N-fiber bundle on the linear rig and compare their hydraulics.

From a run folder (run.json + timeseries.parquet, as `mckibben walk --out` writes it):
- the stroke of the joint's muscle on `side`: its strain from the joint angle through the
  muscle's own geometry (robot/model.py: eps = eps0 + r q / l0 for the flexor, eps0 - r q / l0
  for the extensor), stroke = eps l0, which is what the rig prescribes;
- the force: from a cylinder run, the cylinder's force split by sign (pulling on the flexor
  side when it flexes the joint, on the extensor side when it extends it); from a muscle run,
  that muscle's own logged tension.
The joint angle logged is the encoder's: with joint backlash it lags the joint by the play.
Every input is read from RUN; the robot's muscle design comes from the MJCF the run names
(the built-in one when it names none).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mckibben_biped.actuators import dyno
from mckibben_biped.actuators.bundle import Bundle, BundleParams
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.units import psi_to_Pa
from mckibben_biped.actuators.valve import SupplyParams
from mckibben_biped.gaits import JOINTS

SIDES = ("flexor", "extensor")


@dataclass
class Requirement:
    joint: str
    side: str
    time_s: np.ndarray
    stroke_m: np.ndarray
    force_N: np.ndarray
    source: str               # "cylinder load cell" | "muscle tension"
    run: dict                 # run.json
    fiber: object             # the joint's equivalent muscle (FiberParams) on that side
    supply_Pa: float
    fibers: int               # the run's fibers per bundle (1 for single, the default 4 for cylinder runs)
    band: float
    cols: dict                # the run's time series (for the robot's own ledger)


def _config(record: dict, src: str) -> dict:
    cfg = record.get("config")
    if not isinstance(cfg, dict):
        raise InputError("config", cfg, "an object with actuation, fibers, supply_psi (run.json)", src)
    for key in ("actuation", "supply_psi"):
        if key not in cfg:
            raise InputError(f"config.{key}", "missing", "present in run.json", src)
    if cfg["actuation"] not in ("cylinder", "single", "bundle"):
        raise InputError("config.actuation", cfg["actuation"], "cylinder | single | bundle", src)
    return cfg


def extract(run_dir, joint: str, side: str) -> Requirement:
    from mckibben_biped.robot import model as robot_model
    from mckibben_biped.tools import run_io
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError("--from-run", str(d), "a run folder (run.json, timeseries.parquet)", str(d))
    if joint not in JOINTS:
        raise InputError("--joint", joint, " | ".join(JOINTS))
    if side not in SIDES:
        raise InputError("--side", side, " | ".join(SIDES))
    record, cols = run_io.read_run(d)
    src = str(d / "run.json")
    cfg = _config(record, src)
    robot = robot_model.load(cfg.get("model"))
    j = JOINTS.index(joint)
    s = SIDES.index(side)
    design = robot.muscles[2 * j + s]
    angle = f"{joint}.angle_rad"
    if cfg["actuation"] == "cylinder":
        fcol = f"{joint}.cylinder.tension_N"
    else:
        fcol = f"{joint}.{side}.tension_N"
    for c in (angle, fcol):
        if c not in cols:
            raise InputError("column", c, "present in the run's time series", str(d))
    t = np.asarray(cols["time_s"], float)
    q = np.asarray(cols[angle], float)
    F = np.asarray(cols[fcol], float)
    for name, arr in (("time_s", t), (angle, q), (fcol, F)):
        if not np.all(np.isfinite(arr)):
            i = int(np.argmax(~np.isfinite(arr)))
            raise InputError(name, "NaN", "finite values", str(d), f"row {i}")
    if cfg["actuation"] == "cylinder":
        F = np.maximum(F, 0.0) if side == "flexor" else np.maximum(-F, 0.0)
        source = "cylinder load cell"
    else:
        source = "muscle tension"
    l0 = design.fiber.l0_m
    sign = 1.0 if side == "flexor" else -1.0
    eps = design.eps0 + sign * design.moment_arm_m * q / l0
    fibers = 1 if cfg["actuation"] == "single" else int(cfg.get("fibers", 4))
    return Requirement(joint, side, t, eps * l0, F, source, record, design.fiber,
                       psi_to_Pa(float(cfg["supply_psi"])), fibers, float(cfg.get("hysteresis_band", 0.10)), cols)


def replay(req: Requirement, n_fibers: int | None = None) -> dict:
    """The requirement on the rig: single equivalent muscle and an N-fiber bundle."""
    n = n_fibers or (req.fibers if req.fibers > 1 else 4)
    supply = SupplyParams(supply_Pa=req.supply_Pa)
    out = {}
    for name, k in (("single", 1), ("bundle", n)):
        b = Bundle(BundleParams(equivalent=req.fiber, n_fibers=k, hysteresis_band=req.band), req.run.get("model_path"))
        r = dyno.run_profile(b, req.stroke_m, req.force_N, req.time_s, supply, f"{req.joint}.{req.side}")
        s = r.series
        short = s["demand_N"] - s["force_N"]
        out[name] = {"n_fibers": k, "totals": {**{f"{key}_J": v for key, v in r.totals.items()},
                                                "efficiency": r.efficiency(), "switches": int(r.switches),
                                                "ledger_closure_rel": dyno.closure_rel(r.totals),
                                                "shortfall_max_N": float(np.max(short)),
                                                "shortfall_samples": int(np.sum(short > 1e-6 * max(np.max(s["demand_N"]), 1)))},
                     "series": s}
    return out


def robot_ledger(req: Requirement) -> dict | None:
    """That muscle's own ledger in the run (J): the logged powers integrated as the step did."""
    if req.run["config"]["actuation"] == "cylinder":
        return None
    name = f"{req.joint}.{req.side}"
    dt = float(req.run.get("timestep_s", np.median(np.diff(req.time_s))))
    out = {}
    for key, col in (("supply_J", "supply_power_W"), ("throttling_J", "throttling_power_W"),
                     ("delivered_J", "delivered_power_W"), ("returned_J", "returned_power_W")):
        c = f"{name}.{col}"
        if c in req.cols:
            out[key] = float(np.sum(req.cols[c]) * dt)
    mech = np.asarray(req.cols[f"{name}.mechanical_power_W"])
    out["mechanical_positive_J"] = float(np.sum(np.maximum(mech, 0)) * dt)
    out["mechanical_negative_J"] = float(np.sum(np.minimum(mech, 0)) * dt)
    nact = np.asarray(req.cols[f"{name}.active_fibers"])
    out["switches"] = int(np.sum(np.diff(nact) != 0))
    return out


def profile_from_run(run_dir, joint: str, sides=SIDES, n_fibers: int | None = None) -> dict:
    out = {"run": str(run_dir), "joint": joint, "sides": {}}
    for side in sides:
        req = extract(run_dir, joint, side)
        rep = replay(req, n_fibers)
        entry = {"source": req.source, "supply_Pa": req.supply_Pa,
                 "stroke_range_m": [float(req.stroke_m.min()), float(req.stroke_m.max())],
                 "force_max_N": float(req.force_N.max()),
                 "single": rep["single"]["totals"], "bundle": rep["bundle"]["totals"],
                 "bundle_n_fibers": rep["bundle"]["n_fibers"],
                 "series": {"time_s": req.time_s, "stroke_m": req.stroke_m, "force_N": req.force_N,
                            "single_supply_cum_J": dyno.cumulative(rep["single"]["series"], "supply_W"),
                            "bundle_supply_cum_J": dyno.cumulative(rep["bundle"]["series"], "supply_W"),
                            "bundle_active_fibers": rep["bundle"]["series"]["active_fibers"]}}
        robot = robot_ledger(req)
        if robot is not None:
            entry["robot"] = robot
            same = same_steps_replay(run_dir, joint, side)
            entry["rig_same_steps"] = {"ledger": same["rig"], "rel_diff_vs_robot": same["rel_diff"],
                                       "run_effects_not_on_rig": same["run_effects_not_on_rig"]}
        out["sides"][side] = entry
    out["actuation"] = req.run["config"]["actuation"]
    return out


def all_joints(run_dir, n_fibers: int | None = None) -> dict:
    return {"run": str(run_dir), "joints": {j: profile_from_run(run_dir, j, SIDES, n_fibers) for j in JOINTS}}


def without_series(out: dict) -> dict:
    """The JSON view: totals only (the per-sample series are for the plots)."""
    def strip(o):
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if k != "series"}
        return o
    return strip(out)


def table_lines(out: dict) -> list[str]:
    """One row per muscle: the requirement on a single muscle and on the bundle, and rig = robot."""
    first = next(iter(out["joints"].values()))
    nb = next(iter(first["sides"].values()))["bundle_n_fibers"]
    lines = [f"requirements from {out['run']} ({first['actuation']} run); bundle of {nb}",
             f"{'joint':8s} {'side':9s} {'peak N':>7s} {'work J':>7s} | {'single J':>8s} {'eff':>5s} | "
             f"{'bundle J':>8s} {'eff':>5s} {'sw':>4s} {'saving':>7s} | {'rig=robot':>9s}"]
    for j, o in out["joints"].items():
        for side, e in o["sides"].items():
            s, b = e["single"], e["bundle"]
            same = e.get("rig_same_steps")
            rr = f"{max(same['rel_diff_vs_robot'].values()):9.1e}" if same else f"{'-':>9s}"
            lines.append(f"{j:8s} {side:9s} {e['force_max_N']:7.0f} {b['mechanical_positive_J']:7.1f} | "
                         f"{s['supply_J']:8.1f} {s['efficiency']:5.3f} | {b['supply_J']:8.1f} {b['efficiency']:5.3f} "
                         f"{b['switches']:4d} {100 * (1 - b['supply_J'] / max(s['supply_J'], 1e-300)):6.1f}% | {rr}")
    return lines


def summary_lines(out: dict) -> list[str]:
    lines = [f"{out['joint']} from {out['run']} ({out['actuation']} run)",
             f"{'side':9s} {'actuator':9s} {'supply J':>9s} {'work J':>8s} {'eff':>6s} {'switches':>8s} "
             f"{'throttling J':>12s} {'returned J':>10s}"]
    for side, e in out["sides"].items():
        rows = [("single", e["single"]), (f"bundle{e['bundle_n_fibers']}", e["bundle"])]
        if "robot" in e:
            rows.append(("robot", dict(e["robot"], efficiency=e["robot"]["mechanical_positive_J"]
                                       / max(e["robot"]["supply_J"], 1e-300))))
        if "rig_same_steps" in e:
            rows.append(("rig=robot", dict(e["rig_same_steps"]["ledger"], efficiency=e["rig_same_steps"]["ledger"]
                                           ["mechanical_positive_J"] / max(e["rig_same_steps"]["ledger"]["supply_J"], 1e-300))))
        for name, t in rows:
            lines.append(f"{side:9s} {name:9s} {t['supply_J']:9.2f} {t['mechanical_positive_J']:8.2f} "
                         f"{t['efficiency']:6.3f} {t['switches']:8d} {t.get('throttling_J', float('nan')):12.2f} "
                         f"{t.get('returned_J', float('nan')):10.2f}")
    for side, e in out["sides"].items():
        if "rig_same_steps" in e:
            worst = max(e["rig_same_steps"]["rel_diff_vs_robot"].values())
            lines.append(f"{side}: rig on the robot's own command and valve vs robot ledger: largest relative "
                         f"difference {worst:.1e} (supply, throttling, delivered, mechanical)")
    return lines


def plot(out: dict, prefix) -> list[Path]:
    """Fig. 9-style: force profile and stroke trajectory of each side, and cumulative supply."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mckibben_biped.actuators.units import N_to_lbf, m_to_in
    from mckibben_biped.tools.fileio import save_figure
    prefix = Path(prefix)
    sides = list(out["sides"])
    fig, axes = plt.subplots(3, len(sides), figsize=(5.5 * len(sides), 8.5), squeeze=False, sharex=True)
    for c, side in enumerate(sides):
        s = out["sides"][side]["series"]
        t = np.asarray(s["time_s"])
        axes[0, c].plot(t, N_to_lbf(np.asarray(s["force_N"])))
        axes[0, c].set_ylabel("force (lbf)")
        axes[0, c].set_title(f"{out['joint']} {side}: {out['sides'][side]['source']}")
        axes[1, c].plot(t, m_to_in(np.asarray(s["stroke_m"])))
        axes[1, c].set_ylabel("stroke (in)")
        tm = t[:-1] + 0.5 * np.diff(t)
        axes[2, c].plot(tm, s["single_supply_cum_J"], label="single")
        axes[2, c].plot(tm, s["bundle_supply_cum_J"], "--", label=f"bundle ({out['sides'][side]['bundle_n_fibers']})")
        axes[2, c].set_ylabel("supply energy (J)")
        axes[2, c].set_xlabel("time (s)")
        axes[2, c].legend()
    fig.suptitle(f"{out['joint']} requirement from the walking run, replayed on the rig (cf. paper Fig. 9)")
    p = prefix.with_name(prefix.name + "_fig9.png")
    save_figure(fig, p)
    return [p]


# --- rig = robot: the same component steps, fed the run's own command ---------------------

from mckibben_biped.actuators import kernels as K   # noqa: E402
from mckibben_biped.actuators.kernels import jit     # noqa: E402


@jit
def _same_steps(q, qd, tau, sign, r, eps0, l0, r0, alpha0, fcoef, ecoef, n_max, band, ps, pt, tau_v, dt, out):
    """The muscle branch of robot/step_logic.control_step, per logged step, on the rig:
    strain and shortening speed from the joint, recruitment for the demand, pressure command,
    the valve's first-order lag (integrated as MuJoCo integrates `act`, explicit Euler), the
    fibers' tension and flow, and the valve's power split. Kernels only; no formula here."""
    a, b = K.fiber_ab(alpha0)
    e_id = K.ideal_free_strain(alpha0)
    p = 0.0
    n = 0
    for k in range(q.shape[0]):
        demand = sign * tau[k] / r
        eps = eps0 + sign * r * q[k] / l0
        v_short = sign * r * qd[k]
        cap = K.tuned_force_ab(ps, eps, a, b, e_id, fcoef, ecoef)
        n = K.recruit(demand, cap, n, n_max, band)
        p_cmd = K.pressure_for_force_ab(demand / n, eps, a, b, e_id, fcoef, ecoef, ps) if n > 0 else 0.0
        tension = n * K.tuned_force_ab(p, eps, a, b, e_id, fcoef, ecoef)
        flow = n * K.dvolume_deps(eps, r0, l0, alpha0) * v_short / l0
        sw, tw, dw, rw = K.valve_powers(ps, pt, p, flow)
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = sw, tw, dw, rw
        out[k, 4], out[k, 5], out[k, 6], out[k, 7] = tension * v_short, tension, p, n
        p += dt * (p_cmd - p) / tau_v


def same_steps_replay(run_dir, joint: str, side: str) -> dict:
    """The run's muscle on the rig, commanded as the robot commanded it; both ledgers (J)."""
    from mckibben_biped.robot import model as robot_model
    req = extract(run_dir, joint, side)
    cfg = req.run["config"]
    src = str(Path(run_dir) / "run.json")
    if cfg["actuation"] == "cylinder":
        raise InputError("config.actuation", "cylinder", "a muscle run (single | bundle) for the rig = robot check", src)
    tcol = f"{joint}.torque_demand_Nm"
    for c in (tcol, f"{joint}.velocity_rad_s"):
        if c not in req.cols:
            raise InputError("column", c, "present in the run's time series", str(run_dir))
    robot = robot_model.load(cfg.get("model"))
    j, s = JOINTS.index(joint), SIDES.index(side)
    design = robot.muscles[2 * j + s]
    fib = design.fiber.scaled(1.0 / req.fibers)
    dt = float(req.run["timestep_s"])
    out = np.zeros((req.time_s.size, 8))
    _same_steps(np.asarray(req.cols[f"{joint}.angle_rad"], float), np.asarray(req.cols[f"{joint}.velocity_rad_s"], float),
                np.asarray(req.cols[tcol], float), 1.0 if side == "flexor" else -1.0, design.moment_arm_m, design.eps0,
                fib.l0_m, fib.r0_m, fib.alpha0_rad, fib.blocked_force_fit.as_array(), fib.free_strain_fit.as_array(),
                req.fibers, req.band, req.supply_Pa, 0.0, float(cfg.get("valve_tau_s", 0.010)), dt, out)
    mech = out[:, 4]
    rig = {"supply_J": float(out[:, 0].sum() * dt), "throttling_J": float(out[:, 1].sum() * dt),
           "delivered_J": float(out[:, 2].sum() * dt), "returned_J": float(out[:, 3].sum() * dt),
           "mechanical_positive_J": float(np.maximum(mech, 0).sum() * dt),
           "mechanical_negative_J": float(np.minimum(mech, 0).sum() * dt),
           "switches": int(np.sum(np.diff(out[:, 7]) != 0))}
    robot_l = robot_ledger(req)
    rel = {k: abs(rig[k] - robot_l[k]) / max(abs(robot_l[k]), 1e-300)
           for k in ("supply_J", "throttling_J", "delivered_J", "mechanical_positive_J")}
    effects = {k: cfg.get(k) for k in ("supply_droop_Pa_s_m3", "line_compliance_m3_Pa") if cfg.get(k)}
    if any(float(b) for b in cfg.get("joint_backlash_rad", ())):
        effects["joint_backlash_rad"] = cfg["joint_backlash_rad"]
    return {"joint": joint, "side": side, "rig": rig, "robot": robot_l, "rel_diff": rel,
            "tension_max_abs_diff_N": float(np.max(np.abs(out[:, 5] - req.cols[f"{joint}.{side}.tension_N"]))),
            "run_effects_not_on_rig": effects}
