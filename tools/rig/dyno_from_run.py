"""A joint's force-stroke requirement taken from a walking run, replayed on the dynamometer.

The paper's steps 2 and 3: measure each joint's actuator force (load cells in line with the
cylinders) and displacement (encoders) on the walking robot, then prescribe that profile to a
single muscle and to an N-fiber bundle on the linear rig and compare their hydraulics.

From a run folder (run.json + timeseries.parquet, as `mckibben walk --out` writes it):
- the stroke of the joint's muscle on `side`: its strain from the joint angle through the
  muscle's own geometry (robot/model.py: eps = eps0 + r q / l0 for the flexor, eps0 - r q / l0
  for the extensor), stroke = eps l0; its shortening speed from the joint speed the same way;
- the requirement: the joint's net actuator force F, signed to the side: +F on the flexor,
  -F on the extensor. From a cylinder run F is the cylinder's force (its load cell); from a
  muscle run it is flexor minus extensor tension. A negative requirement means the other muscle
  of the pair works: the rig's controller releases this one (as the robot's allocation asks an
  antagonist for -|tau|/r). The force profile the muscle pulls is its positive part.
The joint angle logged is the encoder's: with joint backlash it lags the joint by the play.
Every input is read from RUN (the run's own RunConfig rebuilt from run.json); the muscle design
comes from the MJCF the run names (the built-in one when it names none).

The rig runs the robot's own component step, actuators.bundle.step_bundle, with the run's
parameter row (bundle_row: fibers, band, valve switching time and dwell, demand filter, return
pressure, oil stiffness, valve time constant), one logged step per rig step, the pressure
advanced as MuJoCo advances `act`, every step booked by ledger.book.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mckibben_biped.actuators import dyno
from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.bundle import Bundle
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.params import is_number
from mckibben_biped.actuators.valve import ValveParams
from mckibben_biped.gaits import JOINTS

SIDES = ("flexor", "extensor")
# the per-muscle powers a muscle run logs, and the ledger terms they integrate to
LOGGED = (("supply_J", "supply_power_W"), ("meter_in_throttling_J", "meter_in_power_W"),
          ("meter_out_throttling_J", "meter_out_power_W"), ("throttling_J", "throttling_power_W"),
          ("delivered_J", "delivered_power_W"), ("fiber_loss_J", "fiber_loss_power_W"),
          ("returned_J", "returned_power_W"))


@dataclass
class Requirement:
    joint: str
    side: str
    time_s: np.ndarray
    stroke_m: np.ndarray      # contraction from the muscle's rest length
    v_short_m_s: np.ndarray   # shortening speed
    demand_N: np.ndarray      # signed requirement (negative: the other side works)
    source: str               # "cylinder load cell" | "muscle tensions"
    run: dict                 # run.json
    design: object            # robot.model.MuscleDesign of that side
    config: object            # the run's RunConfig
    cols: dict                # the run's time series

    @property
    def force_N(self) -> np.ndarray:
        return np.maximum(self.demand_N, 0.0)

    @property
    def fibers(self) -> int:
        return self.config.bundle().n_fibers


def _config(record: dict, src: str):
    """The run's RunConfig, rebuilt from run.json and validated by its own checks."""
    from mckibben_biped.robot.run import SCHEMES, RunConfig, config_kwargs
    cfg = record.get("config")
    if not isinstance(cfg, dict):
        raise InputError("config", cfg, "an object with actuation, fibers, supply_Pa (run.json)", src)
    cfg = config_kwargs(cfg)
    for key in ("actuation", "supply_Pa"):
        if key not in cfg:
            raise InputError(f"config.{key}", "missing", "present in run.json", src)
    if cfg["actuation"] not in SCHEMES:
        raise InputError("config.actuation", cfg["actuation"], " | ".join(SCHEMES), src)
    names = {f.name for f in dataclasses.fields(RunConfig)}
    kw = {k: v for k, v in cfg.items() if k in names}
    if isinstance(kw.get("joint_backlash_rad"), list):
        kw["joint_backlash_rad"] = tuple(kw["joint_backlash_rad"])
    # RunConfig's own range checks compare numbers, so a string or a list in a numeric field
    # would fail there with a TypeError, or reach the compiled step: refuse it here, by name
    for f in dataclasses.fields(RunConfig):
        d, v = f.default, kw.get(f.name)
        if f.name in kw and is_number(d) and not (is_number(v) and math.isfinite(v)):
            raise InputError(f"config.{f.name}", v, "a finite number", src)
    try:
        return RunConfig(**kw).validate()
    except InputError as e:
        raise InputError("config." + e.field.lstrip("-").replace("-", "_"), e.value, e.accepted, src) from None
    except (TypeError, ValueError) as e:
        raise InputError("config", str(e), "the fields of a run's RunConfig", src) from None


def _column(cols, name, where):
    if name not in cols:
        raise InputError("column", name, "present in the run's time series", where)
    a = np.ascontiguousarray(cols[name], dtype=float)
    if not np.all(np.isfinite(a)):
        raise InputError(name, "NaN", "finite values", where, f"row {int(np.argmax(~np.isfinite(a)))}")
    return a


def extract(run_dir, joint: str, side: str) -> Requirement:
    from mckibben_biped.robot import model as robot_model
    from mckibben_biped.robot.run import is_cylinder
    from mckibben_biped.tools.io import run_dir as run_io
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError("--from-run", str(d), "a run folder (run.json, timeseries.parquet)", str(d))
    if joint not in JOINTS:
        raise InputError("--joint", joint, " | ".join(JOINTS) + " | all")
    if side not in SIDES:
        raise InputError("--side", side, " | ".join(SIDES))
    record, cols = run_io.read_run(d)
    cfg = _config(record, str(d / "run.json"))
    if "timestep_s" in record:   # the rig replays one logged step per interval of this length
        ts = record["timestep_s"]
        if not is_number(ts) or not 0.0 < ts <= 1.0:
            raise InputError("timestep_s", ts, "a number in (0, 1] s (the run's step)", str(d / "run.json"))
    robot = robot_model.load(cfg.model)
    design = robot.muscles[2 * JOINTS.index(joint) + SIDES.index(side)]
    t = _column(cols, "time_s", str(d))
    q = _column(cols, f"{joint}.angle_rad", str(d))
    qd = _column(cols, f"{joint}.velocity_rad_s", str(d))
    if is_cylinder(cfg.actuation):
        net, source = _column(cols, f"{joint}.cylinder.tension_N", str(d)), "cylinder load cell"
    else:
        net = _column(cols, f"{joint}.flexor.tension_N", str(d)) - _column(cols, f"{joint}.extensor.tension_N", str(d))
        source = "muscle tensions"
    sign = 1.0 if side == "flexor" else -1.0
    l0, r = design.fiber.l0_m, design.moment_arm_m
    eps = design.eps0 + sign * r * q / l0
    return Requirement(joint, side, t, eps * l0, sign * r * qd, sign * net, source, record, design, cfg, cols)


def rig_run(req: Requirement, n_fibers: int, demand_N=None, stroke_m=None, v_short_m_s=None) -> dict:
    """The side's muscle (n_fibers of 1/n_fibers of its area) on the rig (actuators.dyno) under the
    run's circuit: its demand, stroke and shortening speed per logged step (the requirement's unless
    given). One rig interval per logged step: the last sample is held one more step, so every
    logged step is replayed and booked, as the robot booked it."""
    cfg = req.config
    bundle = Bundle(dataclasses.replace(cfg.bundle(), equivalent=req.design.fiber, n_fibers=n_fibers))
    dt = float(req.run.get("timestep_s", np.median(np.diff(req.time_s))))
    ext = lambda a: np.append(np.asarray(a, dtype=float), float(np.asarray(a)[-1]))
    t = np.append(req.time_s, req.time_s[-1] + dt)
    x = ext(req.stroke_m if stroke_m is None else stroke_m)
    v = ext(req.v_short_m_s if v_short_m_s is None else v_short_m_s)
    demand = ext(req.demand_N if demand_N is None else demand_N)
    r = dyno.run_profile(bundle, x, demand, t, cfg.supply(), f"{req.joint}.{req.side}", ValveParams(tau_s=cfg.valve_tau_s),
                         cfg.line(), velocity_m_s=v, allow_negative_demand=True)
    tt = r.totals
    # no mechanical_integrated: the rig imposes the stroke, so no integrator moves the load with
    # the force and the ledger's 0.0 there would read as "no work" (actuators/ledger.py)
    totals = {f"{k}_J": val for k, val in tt.items() if k != "mechanical_integrated"}
    totals.update(efficiency=r.efficiency(), switches=int(r.switches), ledger_closure_rel=LG.closure_rel(tt),
                  mechanical_closure_rel=LG.mechanical_closure_rel(tt),
                  shortfall_max_N=float(np.max(np.maximum(demand[:-1], 0) - r.series["force_N"])))
    s = r.series
    series = {"tension_N": s["force_N"], "pressure_Pa": s["pressure_Pa"], "active_fibers": s["active_fibers"],
              "supply_cum_J": dyno.cumulative(s, "supply_W")}
    return {"n_fibers": n_fibers, "totals": totals, "series": series}


def robot_ledger(req: Requirement) -> dict | None:
    """That muscle's own ledger in the run (J): its logged powers integrated as the step booked them."""
    from mckibben_biped.robot.run import is_cylinder
    if is_cylinder(req.config.actuation):
        return None
    name = f"{req.joint}.{req.side}"
    dt = float(req.run.get("timestep_s", np.median(np.diff(req.time_s))))
    out = {key: float(np.sum(_column(req.cols, f"{name}.{col}", name)) * dt) for key, col in LOGGED}
    mech = _column(req.cols, f"{name}.mechanical_power_W", name)
    out["mechanical_positive_J"] = float(np.sum(np.maximum(mech, 0)) * dt)
    out["mechanical_negative_J"] = float(np.sum(np.minimum(mech, 0)) * dt)
    # on/off valve switches as the bundle counts them: fiber 0 rides on the proportional valve
    onoff = np.maximum(_column(req.cols, f"{name}.active_fibers", name) - 1.0, 0.0)
    out["switches"] = int(np.sum(np.diff(onoff) != 0))
    out["efficiency"] = out["mechanical_positive_J"] / out["supply_J"] if out["supply_J"] > 0 else 0.0
    return out


def same_steps_replay(run_dir, joint: str, side: str, req: Requirement | None = None, inputs: str = "log") -> dict:
    """Rig = robot: the run's muscle on the rig, commanded as the robot commanded it, with the run's
    fibers and circuit; its ledger against the robot's own.

    inputs="log": the muscle's own logged demand, strain and shortening speed (what the step was fed).
    inputs="encoder": what a lab has without those channels: the strain and speed from the joint's
    encoder through the muscle geometry, the demand rebuilt from the robot's allocation
    (robot/step_logic.actuator_step: an antagonist is asked for -|tau|/r, the agonist for |tau|/r plus
    the antagonist's tension)."""
    req = req or extract(run_dir, joint, side)
    robot_l = robot_ledger(req)
    if robot_l is None:
        raise InputError("config.actuation", req.config.actuation,
                         "a muscle run (single | bundle) for the rig = robot check", str(Path(run_dir) / "run.json"))
    name = f"{joint}.{side}"
    logged = all(f"{name}.{c}" in req.cols for c in ("demand_N", "strain", "shortening_velocity_m_s"))
    if inputs == "log" and logged:
        demand = _column(req.cols, f"{name}.demand_N", str(run_dir))
        stroke = _column(req.cols, f"{name}.strain", str(run_dir)) * req.design.fiber.l0_m
        v = _column(req.cols, f"{name}.shortening_velocity_m_s", str(run_dir))
        used = "log"
    else:
        other = SIDES[1 - SIDES.index(side)]
        tau = _column(req.cols, f"{joint}.torque_demand_Nm", str(run_dir))
        t_other = _column(req.cols, f"{joint}.{other}.tension_N", str(run_dir))
        need = np.abs(tau) / req.design.moment_arm_m
        demand = np.where((tau >= 0.0) == (side == "flexor"), need + t_other, -need)
        stroke, v, used = req.stroke_m, req.v_short_m_s, "encoder"
    rig = rig_run(req, req.fibers, demand, stroke, v)
    keys = [k for k, _ in LOGGED] + ["mechanical_positive_J", "mechanical_negative_J"]
    rel = {k: abs(rig["totals"][k] - robot_l[k]) / abs(robot_l[k]) for k in keys if robot_l[k] != 0}
    cfg = req.config
    effects = {k: getattr(cfg, k) for k in ("supply_droop_Pa_s_m3", "line_compliance_m3_Pa") if getattr(cfg, k)}
    if any(float(b) for b in cfg.joint_backlash_rad):
        effects["joint_backlash_rad"] = list(cfg.joint_backlash_rad)
    return {"joint": joint, "side": side, "inputs": used, "rig": rig["totals"], "robot": robot_l, "rel_diff": rel,
            "tension_max_abs_diff_N": float(np.max(np.abs(rig["series"]["tension_N"]
                                                          - req.cols[f"{joint}.{side}.tension_N"]))),
            "run_effects_not_on_rig": effects}


def profile_from_run(run_dir, joint: str, sides=SIDES, n_fibers: int | None = None) -> dict:
    """The requirement of each side on a single muscle and an N-fiber bundle (and, for a muscle
    run, the robot's own ledger and the rig = robot check)."""
    out = {"run": str(run_dir), "joint": joint, "sides": {}}
    for side in sides:
        req = extract(run_dir, joint, side)
        n = n_fibers or (req.fibers if req.fibers > 1 else 4)
        single, bundle = rig_run(req, 1), rig_run(req, n)
        entry = {"source": req.source, "supply_Pa": req.config.supply().supply_Pa,
                 "stroke_range_m": [float(req.stroke_m.min()), float(req.stroke_m.max())],
                 "force_max_N": float(req.force_N.max()),
                 "single": single["totals"], "bundle": bundle["totals"], "bundle_n_fibers": n,
                 "series": {"time_s": req.time_s, "stroke_m": req.stroke_m, "force_N": req.force_N,
                            "single_supply_cum_J": single["series"]["supply_cum_J"],
                            "bundle_supply_cum_J": bundle["series"]["supply_cum_J"],
                            "bundle_active_fibers": bundle["series"]["active_fibers"]}}
        robot = robot_ledger(req)
        if robot is not None:
            entry["robot"] = robot
            same = same_steps_replay(run_dir, joint, side, req)
            entry["rig_same_steps"] = {"ledger": same["rig"], "rel_diff_vs_robot": same["rel_diff"],
                                       "run_effects_not_on_rig": same["run_effects_not_on_rig"]}
        out["sides"][side] = entry
    out["actuation"] = req.config.actuation
    return out


def all_joints(run_dir, n_fibers: int | None = None) -> dict:
    return {"run": str(run_dir), "joints": {j: profile_from_run(run_dir, j, SIDES, n_fibers) for j in JOINTS}}
