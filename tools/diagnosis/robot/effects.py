"""Candidate effects for the robot diagnosis: plug-ins with an id, bounded parameters, an apply.

`apply(setup, target, values) -> Setup` builds the modified simulation: a list of MJCF edits
(an MjSpec edit: joint frictionloss / damping, body mass, geom solref / friction) and
RunConfig field changes (supply droop, line compliance, supply pressure). `Simulator`
runs a Setup:

- edits of fields MuJoCo copies verbatim into the compiled model (dof frictionloss and
  damping, geom solref and friction) are written into the nominal model in place and
  undone after the run (no recompile: ~0.1 s a run instead of ~0.4 s). The compiled
  values are identical to those of the MjSpec-edited file, and the feed-forward
  (robot/feedforward.py, RNEA on the MJCF file) does not depend on them;
- mass edits change the feed-forward's model too: the MjSpec-edited spec is written to a
  temporary MJCF that the feed-forward reads, and the compiled model gets the same masses
  and inertias in place followed by mj_setConst (matches the recompiled file to 1e-15).

Joint backlash is not among the candidates: a hinge in MJCF has no dead band, and modelling
one honestly (a second, free-within-limits hinge in series with a stiff coupling per joint)
changes the model's DOF layout that robot/model.py validates. Left out.
"""
from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass, field

import mujoco
import numpy as np

from mckibben_biped.actuators.params import spec
from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools.diagnosis.plugins import Param, Registry

SEGMENTS = ("torso", "thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l")
FOOT_GEOMS = ("foot_r_geom", "foot_l_geom")
FLOOR_GEOM = "floor"


@dataclass(frozen=True)
class Edit:
    """One MJCF edit: (element kind, element name, field, value). mass_scale scales mass and inertia."""

    kind: str     # joint | body | geom
    name: str
    field: str    # frictionloss | damping | mass_scale | solref0 | friction0
    value: float


@dataclass(frozen=True)
class Setup:
    edits: tuple = ()
    cfg: dict = field(default_factory=dict)   # RunConfig fields to replace
    supply_scale: float = 1.0                 # multiplies the replayed supply_Pa

    def plus(self, edits=(), cfg=None, supply_scale=1.0):
        return Setup(self.edits + tuple(edits), {**self.cfg, **(cfg or {})}, self.supply_scale * supply_scale)


@dataclass(frozen=True)
class Effect:
    id: str
    per: str | None            # "joint", "segment" or None (global)
    params: tuple
    signature: str             # what it changes, for the report
    _apply: object = None

    def targets(self):
        return JOINTS if self.per == "joint" else SEGMENTS if self.per == "segment" else (None,)

    def apply(self, setup: Setup, target, values: dict) -> Setup:
        for p in self.params:
            v = values[p.name]
            if not (p.lo - 1e-12 <= v <= p.hi + 1e-12):
                raise ValueError(f"{self.id}.{p.name} = {v} outside [{p.lo}, {p.hi}]")
        return self._apply(setup, target, values)


def _friction(setup, joint, v):
    return setup.plus([Edit("joint", joint, "frictionloss", v["frictionloss_Nm"]),
                       Edit("joint", joint, "damping", v["damping_Nms"])])


def _mass(setup, seg, v):
    return setup.plus([Edit("body", seg, "mass_scale", v["mass_scale"])])


def _ground(setup, _t, v):
    e = [Edit("geom", g, "solref0", v["timeconst_s"]) for g in FOOT_GEOMS]
    # contact friction is the larger of the two geoms' (MuJoCo's default mixing): set both
    e += [Edit("geom", g, "friction0", v["friction"]) for g in FOOT_GEOMS + (FLOOR_GEOM,)]
    return setup.plus(e)


def _backlash(setup, joint, v):
    b = list(setup.cfg.get("joint_backlash_rad", (0.0,) * len(JOINTS)))
    b[JOINTS.index(joint)] = v["backlash_rad"]
    return setup.plus(cfg={"joint_backlash_rad": tuple(b)})


def _droop(setup, _t, v):
    return setup.plus(cfg={"supply_droop_Pa_s_m3": v["droop_Pa_s_m3"]})


def _line(setup, _t, v):
    return setup.plus(cfg={"line_compliance_m3_Pa": v["compliance_m3_Pa"]})


def _calib(setup, _t, v):
    return setup.plus(supply_scale=1.0 + v["supply_offset_frac"])


REGISTRY = Registry()
register = REGISTRY.register


register(Effect("joint_friction", "joint",
                (Param(name="frictionloss_Nm", unit="N m", lo=0.0, hi=10.0, nominal=0.0, ref=1.5),
                 Param(name="damping_Nms", unit="N m s/rad", lo=0.0, hi=10.0, nominal=0.5, ref=2.5)),
                "the joint's own tracking lag and its muscles' pressure and supply power rise; "
                "Coulomb part at velocity reversals, viscous part at peak speed", _friction))
register(Effect("joint_backlash", "joint", (Param(name="backlash_rad", unit="rad", lo=0.0, hi=0.1,
                                                  nominal=0.0, ref=0.02),),
                "play between the joint and its encoder (RunConfig.joint_backlash_rad): the logged angle "
                "stalls for b/q' after each velocity reversal of that joint, then the controller catches "
                "up; a tracking error at reversals without the pressure rise friction needs", _backlash))
register(Effect("mass_error", "segment", (Param(name="mass_scale", unit="1", lo=0.6, hi=1.6, nominal=1.0, ref=1.25),),
                "gravity and inertia load (and the feed-forward) of the segment's joints; stance-phase "
                "pressure level and foot force", _mass))
register(Effect("ground_compliance", None,
                (Param(name="timeconst_s", unit="s", lo=0.002, hi=0.05, nominal=0.004, ref=0.012),
                 Param(name="friction", unit="1", lo=0.2, hi=2.0, nominal=1.0, ref=0.5)),
                "foot contact: normal-force peaks at heel strike, ankle angle and stance-phase sinkage", _ground))
register(Effect("supply_pressure_droop", None, (Param(name="droop_Pa_s_m3", unit="Pa s/m^3", lo=0.0, hi=2e10,
                                                      nominal=0.0, ref=2e9),),
                "all muscles lose capacity when the total flow is high: more fibers recruited, "
                "tracking lag at flow peaks", _droop))
register(Effect("line_compliance", None, (Param(name="compliance_m3_Pa", unit="m^3/Pa", lo=0.0, hi=1e-10,
                                                nominal=0.0, ref=5e-12),),
                "extra flow C dp/dt at every pressure change: supply energy up, pressure rise delayed", _line))
register(Effect("calibration_only", None, (Param(name="supply_offset_frac", unit="1", lo=-0.2, hi=0.2,
                                                 nominal=0.0, ref=0.05),),
                "a supply-pressure calibration offset: capacity of every muscle scales together", _calib))


# ----------------------------------------------------------------------------- MjSpec edits

def edit_spec(spec: "mujoco.MjSpec", edits) -> "mujoco.MjSpec":
    for e in edits:
        if e.kind == "joint":
            j = spec.joint(e.name)
            if e.field == "damping":       # MjSpec holds damping as a 3-vector; [0] is the linear one
                dmp = np.array(j.damping, dtype=float)
                dmp[0] = e.value
                j.damping = dmp
            else:
                j.frictionloss = float(e.value)
        elif e.kind == "body":
            b = spec.body(e.name)
            b.mass = float(b.mass) * e.value
            b.inertia = np.asarray(b.inertia) * e.value
        elif e.kind == "geom":
            g = spec.geom(e.name)
            if e.field == "solref0":
                sr = np.array(g.solref, dtype=float)
                sr[0] = e.value
                g.solref = sr
            else:
                fr = np.array(g.friction, dtype=float)
                fr[0] = e.value
                g.friction = fr
        else:
            raise ValueError(e.kind)
    return spec


def write_modified_mjcf(base_path, edits, out_path) -> str:
    """The nominal MJCF with `edits` applied through MjSpec, written to out_path."""
    spec = edit_spec(mujoco.MjSpec.from_file(str(base_path)), edits)
    spec.compile()
    with open(out_path, "w") as fh:
        fh.write(spec.to_xml())
    return str(out_path)


# ----------------------------------------------------------------------------- simulator

class Simulator:
    """Replays the run's config on the nominal model with a Setup applied."""

    def __init__(self, model_path, cfg, cycle, duration_s: float):
        from mckibben_biped.robot import model as robot_model
        from mckibben_biped.robot.run import Runner
        self.model_path = str(model_path or robot_model.default_model_path())
        self.cfg = dataclasses.replace(cfg, duration_s=float(duration_s), model=None,
                                       supply_droop_Pa_s_m3=0.0, line_compliance_m3_Pa=0.0,
                                       joint_backlash_rad=(0.0,) * len(JOINTS))
        self.cycle = cycle
        self.runner = Runner(robot_model.load(self.model_path), compiled=cfg.compiled)
        self.n_sims = 0
        self.sim_s = 0.0          # simulated seconds, all replays together

    def _cfg(self, setup: Setup, duration_s=None):
        c = dataclasses.replace(self.cfg, **setup.cfg)
        if duration_s is not None:
            c = dataclasses.replace(c, duration_s=float(duration_s))
        if setup.supply_scale != 1.0:
            lo, hi = spec(RunConfig, "supply_Pa")["lo"], spec(RunConfig, "supply_Pa")["hi"]
            c = dataclasses.replace(c, supply_Pa=float(np.clip(c.supply_Pa * setup.supply_scale, lo, hi)))
        return c

    def run(self, setup: Setup, duration_s: float | None = None):
        """(RunResult, timeseries columns) of the modified simulation; duration_s: a shorter
        replay than the analysed window (the screen and the fits look at the train cycles only)."""
        from mckibben_biped.robot import results
        self.n_sims += 1
        self.sim_s += float(duration_s if duration_s is not None else self.cfg.duration_s)
        cfg = self._cfg(setup, duration_s)
        robot = self.runner.robot
        m = robot.model
        saved = (m.dof_frictionloss.copy(), m.dof_damping.copy(), m.geom_solref.copy(), m.geom_friction.copy(),
                 m.body_mass.copy(), m.body_inertia.copy(), robot.path, robot.mass_kg)
        tmp = None
        try:
            for e in setup.edits:
                if e.kind == "joint":
                    dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, e.name)]
                    getattr(m, "dof_" + e.field)[dof] = e.value
                elif e.kind == "geom":
                    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, e.name)
                    (m.geom_solref if e.field == "solref0" else m.geom_friction)[g, 0] = e.value
                else:
                    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, e.name)
                    m.body_mass[b] *= e.value
                    m.body_inertia[b] *= e.value
            if any(e.kind == "body" for e in setup.edits):
                # the feed-forward reads masses from the MJCF file: give it the MjSpec-edited one
                # (the built-in MJCF has no assets, so a file in the temp folder compiles the same).
                # The in-place edit plus mj_setConst matches that file's compiled model to 1e-15.
                fd, tmp = tempfile.mkstemp(suffix=".xml", prefix="diag_robot_")
                os.close(fd)
                write_modified_mjcf(self.model_path, setup.edits, tmp)
                mujoco.mj_setConst(m, self.runner.d)
                robot.path = tmp
                robot.mass_kg = float(np.sum(m.body_mass))
            res = self.runner.run(self.cycle, cfg)
        finally:
            (m.dof_frictionloss[:], m.dof_damping[:], m.geom_solref[:], m.geom_friction[:], m.body_mass[:],
             m.body_inertia[:]) = saved[:6]
            robot.path, robot.mass_kg = saved[6], saved[7]
            if tmp is not None:
                mujoco.mj_setConst(m, self.runner.d)
                os.unlink(tmp)
        return res, results.timeseries(res)
