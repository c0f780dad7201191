"""The run loop: one gait, one actuation scheme, fixed-size arrays filled once.

`simulate()` fills the buffers (robot/layout.py), binds the callbacks, steps MuJoCo in
chunks with no Python per step, and copies each chunk's log out. Everything the user
sees (Parquet, summary, plots, rerun) is written later from the returned `RunResult`.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time as _time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.bundle import DEFAULT_BAND
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.ledger import closure_rel
from mckibben_biped.actuators.units import psi_to_Pa
from mckibben_biped.gaits import JOINTS, GaitCycle
from mckibben_biped.robot import feedforward, layout as L
from mckibben_biped.robot.binding import Binding
from mckibben_biped.robot.model import RobotModel

SCHEMES = ("cylinder", "single", "bundle")
FALL_TORSO_Z_M = 0.55        # torso origin (hip level) below this: fallen
CAPSULE_RADIUS_M = 0.04      # a hip or knee origin closer to the floor than this: touching
DEFAULT_SUPPLY_PSI = 300.0
# PD gains per joint kind (N m/rad, N m s/rad): stiff enough to track the crouched gait.
GAINS = {"hip": (400.0, 20.0), "knee": (400.0, 20.0), "ankle": (200.0, 10.0)}
CHUNK_STEPS = 500


@dataclass(frozen=True)
class RunConfig:
    gait: str = "walk"
    actuation: str = "bundle"
    fibers: int = 4
    supply_psi: float = DEFAULT_SUPPLY_PSI
    duration_s: float | None = None    # None: long enough for 10 m (tools/walking.py)
    speed_scale: float | None = None   # None: the gait's own default (1.0 for most)
    hysteresis_band: float = DEFAULT_BAND
    valve_tau_s: float = 0.010
    model: str | None = None
    grf: str | None = None             # an OpenSim gait's ground-reaction file (None: gaits.grf_name)
    seed: int = 0
    compiled: bool = True
    # Effects for making "real" data (tools/diagnosis); 0 is the nominal, ideal hydraulics.
    supply_droop_Pa_s_m3: float = 0.0
    line_compliance_m3_Pa: float = 0.0
    joint_backlash_rad: tuple = (0.0,) * 6   # per joint (JOINTS order): play before its encoder

    def validate(self):
        if self.actuation not in SCHEMES:
            raise InputError("--actuation", self.actuation, " | ".join(SCHEMES))
        if not (1 <= int(self.fibers) <= 16):
            raise InputError("--fibers", self.fibers, "an integer in [1, 16]")
        if not (10.0 <= self.supply_psi <= 400.0):
            raise InputError("--supply-psi", self.supply_psi, "[10, 400] psi (the fibers' rating is 400 psi)")
        if self.duration_s is not None and not (0.0 < self.duration_s <= 600.0):
            raise InputError("--duration", self.duration_s, "(0, 600] s")
        if self.speed_scale is not None and not (0.25 <= self.speed_scale <= 4.0):
            raise InputError("--speed-scale", self.speed_scale, "[0.25, 4]")
        if not (0.0 <= self.supply_droop_Pa_s_m3 <= 1e12):
            raise InputError("supply_droop_Pa_s_m3", self.supply_droop_Pa_s_m3, "[0, 1e12] Pa s/m^3")
        if len(self.joint_backlash_rad) != 6 or not all(0.0 <= float(b) <= 0.2 for b in self.joint_backlash_rad):
            raise InputError("joint_backlash_rad", self.joint_backlash_rad, "6 values in [0, 0.2] rad")
        if not (0.0 <= self.line_compliance_m3_Pa <= 1e-9):
            raise InputError("line_compliance_m3_Pa", self.line_compliance_m3_Pa, "[0, 1e-9] m^3/Pa")
        if not (0.0 <= self.hysteresis_band < 0.9):
            raise InputError("hysteresis_band", self.hysteresis_band, "[0, 0.9)")
        return self


@dataclass
class RunResult:
    config: RunConfig
    robot: RobotModel
    cycle: GaitCycle
    log: np.ndarray            # (steps, cols), layout.L_*
    acc: np.ndarray            # (nu, 6) ledger totals per actuator, J
    active: np.ndarray         # actuator ids of the scheme in use
    fell: bool
    fall_time_s: float | None
    wall_s: float
    dt: float
    meta: dict = field(default_factory=dict)


def fill_buffers(buf: L.Buffers, robot: RobotModel, cycle: GaitCycle, cfg: RunConfig, hip_height: float):
    m = robot.model
    supply = psi_to_Pa(cfg.supply_psi)
    P = buf.P
    P[L.DT] = m.opt.timestep
    P[L.P_SUPPLY] = supply
    P[L.P_TANK] = 0.0
    P[L.SCHEME] = L.SCHEME_CYLINDER if cfg.actuation == "cylinder" else L.SCHEME_MUSCLE
    n = 1 if cfg.actuation == "single" else int(cfg.fibers)
    P[L.N_FIBERS] = n
    P[L.BAND] = cfg.hysteresis_band
    P[L.TAU_VALVE] = cfg.valve_tau_s
    for b in range(6):
        P[L.LEG_BODY0 + b] = robot.leg_bodies[b]
    P[L.TOUCH_ADR0], P[L.TOUCH_ADR0 + 1] = robot.touch_adr
    P[L.DROOP] = cfg.supply_droop_Pa_s_m3
    P[L.LINE_C] = cfg.line_compliance_m3_Pa
    P[L.BACKLASH0:L.BACKLASH0 + 6] = cfg.joint_backlash_rad
    tab_n = buf.T.shape[0]
    ff = feedforward.table(robot.path, cycle, tab_n, cfg.speed_scale, hip_height)
    P[L.RATE] = 1.0 / ff["period_s"]
    P[L.PHASE0] = 0.0
    P[L.USE_BIAS] = 0.0
    buf.T[:, L.T_Q:L.T_Q + 6] = ff["q"]
    buf.T[:, L.T_QD:L.T_QD + 6] = ff["qd_per_rate"]
    buf.T[:, L.T_FF:L.T_FF + 6] = ff["tau_ff"]
    areas = robot.cylinder_area()
    for j, jn in enumerate(JOINTS):
        kp, kd = GAINS[jn.split("_")[0]]
        buf.JP[j] = 0.0
        buf.JP[j, [L.J_QADR, L.J_DOFADR, L.J_KP, L.J_KD, L.J_ARM, L.J_CYL_AREA]] = (
            robot.joint_qadr[j], robot.joint_dofadr[j], kp, kd, robot.moment_arm_m[j], areas[j])
        buf.JP[j, L.J_ACT_FLEX], buf.JP[j, L.J_ACT_EXT] = robot.muscle_act[j]
        buf.JP[j, L.J_ACT_CYL] = robot.cylinder_act[j]
        for s in range(2):
            k = 2 * j + s
            design = robot.muscles[k]
            fib = design.fiber.scaled(1.0 / n)
            a, b = K.fiber_ab(fib.alpha0_rad)
            row = buf.MP[k]
            row[:] = 0.0
            row[[L.M_A, L.M_B, L.M_EIDEAL, L.M_R0, L.M_L0, L.M_ALPHA0, L.M_EPS0]] = (
                a, b, K.ideal_free_strain(fib.alpha0_rad), fib.r0_m, fib.l0_m, fib.alpha0_rad, design.eps0)
            fc, ec = fib.blocked_force_fit.as_array(), fib.free_strain_fit.as_array()
            if fc.size > L.FIT_SLOTS or ec.size > L.FIT_SLOTS:
                raise InputError("fit coefficients", max(fc.size, ec.size), f"<= {L.FIT_SLOTS} (cubic)")
            row[L.M_FCOEF:L.M_FCOEF + fc.size] = fc
            row[L.M_ECOEF:L.M_ECOEF + ec.size] = ec
    buf.S[:] = 0.0
    buf.S[L.S_LOG_CAP] = buf.LOG.shape[0]
    buf.ACC[:] = 0.0
    buf.LOG[:] = 0.0   # the other scheme's columns are never written: no stale values
    buf.FOUT[:] = 0.0
    buf.ADOT[:] = 0.0


def initial_state(robot: RobotModel, d: mujoco.MjData, cycle: GaitCycle, cfg: RunConfig, hip_height: float):
    """Start on the reference at phase 0, moving at the gait's speed, feet on the floor."""
    m = robot.model
    mujoco.mj_resetData(m, d)
    q, qd, _ = cycle.sample(0.0, cfg.speed_scale)
    for j in range(6):
        d.qpos[robot.joint_qadr[j]] = q[j]
        d.qvel[robot.joint_dofadr[j]] = qd[j]
    d.qvel[0] = cycle.speed_m_s * cfg.speed_scale if math.isfinite(cycle.speed_m_s) else 0.0
    d.qpos[1] = hip_height - 0.90
    mujoco.mj_kinematics(m, d)
    # lower or raise the robot so that its lowest foot corner just touches the floor
    lowest = min(_foot_bottom(m, d, g) for g in robot.foot_geoms)
    d.qpos[1] -= lowest - 1e-4
    mujoco.mj_kinematics(m, d)


def _foot_bottom(m, d, g):
    half = m.geom_size[g]
    corners = np.array([[sx * half[0], 0, sz * half[2]] for sx in (-1, 1) for sz in (-1, 1)])
    world = d.geom_xpos[g] + corners @ d.geom_xmat[g].reshape(3, 3).T
    return float(world[:, 2].min())


class Runner:
    """One MjData, its buffers and (compiled) callbacks, reused across runs of one model."""

    def __init__(self, robot: RobotModel, compiled: bool = True, log_cap: int = CHUNK_STEPS):
        self.robot = robot
        self.d = mujoco.MjData(robot.model)
        self.buf = L.Buffers(robot.model.nu, robot.model.nbody, log_cap=log_cap)
        self.binding = Binding(robot.model, self.d, self.buf, compiled=compiled)

    def run(self, cycle: GaitCycle, cfg: RunConfig, progress: bool = False, on_chunk=None) -> RunResult:
        """Play `cycle` under `cfg`. on_chunk(log_so_far), if given, is called in this thread
        as the stepping starts (no rows yet) and after every chunk, with the log's final rows
        so far (a view; those rows never change afterwards): a recording writes while the
        next chunk steps (tools/recording). It must return at once: the next chunk waits."""
        cfg.validate()
        if cfg.speed_scale is None:
            cfg = dataclasses.replace(cfg, speed_scale=float(cycle.meta.get("default_speed_scale", 1.0)))
        robot, d, buf = self.robot, self.d, self.buf
        m = robot.model
        # only the starting pose depends on it: the robot is then lowered onto the floor
        hip_height = float(cycle.meta.get("hip_height_m", 0.86))
        fill_buffers(buf, robot, cycle, cfg, hip_height)
        initial_state(robot, d, cycle, cfg, hip_height)
        dt = m.opt.timestep
        if cfg.duration_s is None:
            raise InputError("--duration", None, "(0, 600] s")
        steps = int(round(cfg.duration_s / dt))
        log = np.zeros((steps, buf.LOG.shape[1]))
        chunk = buf.LOG.shape[0]
        legz = L.l_legz(m.nu)
        fell, t_fall = False, None
        bar = _progress(steps, progress)
        t0 = _time.perf_counter()
        done = 0
        with self.binding:
            if on_chunk is not None:
                on_chunk(log[:0])   # the stepping starts now
            while done < steps:
                k = min(chunk, steps - done)
                buf.S[L.S_LOG_BASE] = buf.S[L.S_STEP]
                mujoco.mj_step(m, d, nstep=k)
                log[done:done + k] = buf.LOG[:k]
                seg = log[done:done + k]
                bad = (seg[:, L.L_Z] + 0.90 < FALL_TORSO_Z_M) | (seg[:, legz:legz + 6][:, [0, 1, 3, 4]].min(axis=1)
                                                                  < CAPSULE_RADIUS_M)
                done += k
                if bar:
                    bar.update(k)
                if bad.any():
                    fell = True
                    i = int(np.argmax(bad))
                    t_fall = float(seg[i, L.L_TIME])
                    log = log[:done - k + i + 1]
                if on_chunk is not None:
                    on_chunk(log[:done])   # after a fall, log ends at the fall
                if fell:
                    break
        wall = _time.perf_counter() - t0
        if bar:
            bar.close()
        active = (robot.cylinder_act if cfg.actuation == "cylinder" else robot.muscle_act.ravel()).copy()
        return RunResult(cfg, robot, cycle, log, buf.ACC.copy(), active, fell, t_fall, wall, dt,
                         {"hip_height_m": hip_height})


def _progress(total, enabled):
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="step", file=sys.stderr, leave=False)


def totals(res: RunResult) -> dict:
    """Ledger totals overall and per joint (J), and the closure of each."""
    acc = res.acc
    robot = res.robot
    per_joint = {}
    for j, jn in enumerate(JOINTS):
        ids = [robot.cylinder_act[j]] if res.config.actuation == "cylinder" else list(robot.muscle_act[j])
        t = {name: float(acc[ids, c].sum()) for c, name in enumerate(L.ACC_NAMES)}
        t["ledger_closure_rel"] = closure_rel(t)
        per_joint[jn] = t
    overall = {name: float(acc[res.active, c].sum()) for c, name in enumerate(L.ACC_NAMES)}
    overall["ledger_closure_rel"] = closure_rel(overall)
    return {"overall": overall, "per_joint": per_joint}
