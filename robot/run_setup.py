"""A run's start: its buffers filled from the config, the model and the gait
(`fill_buffers`: parameters, the gait table with its feedforward, the component rows,
zeroed states), and MjData put on the gait's first pose with the feet on the floor
(`initial_state`). robot/run.py calls both before it steps.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from mckibben_biped.actuators.bundle import bundle_row
from mckibben_biped.actuators.cylinder import CIRCUIT_INDEPENDENT, CIRCUIT_SERVO4, CylinderParams, cylinder_row
from mckibben_biped.actuators import supply as SUP
from mckibben_biped.actuators.valve import ValveParams
from mckibben_biped.gaits import JOINTS, GaitCycle
from mckibben_biped.robot import balance, feedforward, layout as L
from mckibben_biped.robot.model import DESIGN_SUPPLY_PA, RobotModel
from mckibben_biped.robot.run_config import RunConfig, is_cylinder

# PD gains per joint kind (N m/rad, N m s/rad): stiff enough to track the crouched gait.
GAINS = {"hip": (400.0, 20.0), "knee": (400.0, 20.0), "ankle": (200.0, 10.0)}


def fill_buffers(buf: L.Buffers, robot: RobotModel, cycle: GaitCycle, cfg: RunConfig, hip_height: float,
                 model: mujoco.MjModel | None = None):
    """`model`: the model MuJoCo steps these buffers on (default robot.model), the one the boom's
    pitch spring is set on (_set_boom) and the one whose timestep becomes the step's P[L.DT]
    (the dt every booked work and pressure integration uses), so that a copy stepped at
    another timestep books at its own. An environment passes its physics' own copy, so that it
    leaves robot.model, which other users of `robot` hold, as it was."""
    m = robot.model if model is None else model
    supply, line, bundle = cfg.supply(), cfg.line(), cfg.bundle()
    valve = ValveParams(tau_s=cfg.valve_tau_s)
    P = buf.P
    P[L.DT] = m.opt.timestep
    P[L.P_SUPPLY] = supply.supply_Pa
    P[L.P_TANK] = supply.tank_Pa
    P[L.SCHEME] = L.SCHEME_CYLINDER if is_cylinder(cfg.actuation) else L.SCHEME_MUSCLE
    P[L.CIRCUIT] = CIRCUIT_INDEPENDENT if cfg.actuation == "cylinder_independent" else CIRCUIT_SERVO4
    P[L.TAU_VALVE] = valve.tau_s
    for b in range(6):
        P[L.LEG_BODY0 + b] = robot.leg_bodies[b]
    P[L.TOUCH_ADR0], P[L.TOUCH_ADR0 + 1] = robot.touch_adr
    P[L.DROOP] = supply.droop_Pa_s_m3
    P[L.LINE_C] = line.compliance_m3_Pa
    P[L.BACKLASH0:L.BACKLASH0 + 6] = cfg.joint_backlash_rad
    tab_n = buf.T.shape[0]
    ff = feedforward.table(robot.path, cycle, tab_n, cfg.speed_scale, hip_height, robot.torso_rest_z_m)
    P[L.RATE] = 1.0 / ff["period_s"]
    P[L.PHASE0] = 0.0
    P[L.USE_BIAS] = 0.0
    buf.T[:, L.T_Q:L.T_Q + 6] = ff["q"]
    buf.T[:, L.T_QD:L.T_QD + 6] = ff["qd_per_rate"]
    buf.T[:, L.T_FF:L.T_FF + 6] = ff["tau_ff"]
    buf.T[:, L.T_DREF:L.T_DREF + 2] = ff["ankle_x_m"]
    _set_boom(buf, m, robot, cycle, cfg)
    # the cylinders are sized on the pressure difference they can have, (design supply - p_t) A
    # = margin x sizing force, so a charged return does not cut their force margin
    areas = robot.cylinder_area() * robot.design_supply_Pa / (robot.design_supply_Pa - supply.tank_Pa)
    n = bundle.n_fibers
    for j, jn in enumerate(JOINTS):
        kp, kd = GAINS[jn.split("_")[0]]
        buf.JP[j] = 0.0
        buf.JP[j, [L.J_QADR, L.J_DOFADR, L.J_KP, L.J_KD, L.J_ARM, L.J_CYL_AREA]] = (
            robot.joint_qadr[j], robot.joint_dofadr[j], kp, kd, robot.moment_arm_m[j], areas[j])
        buf.JP[j, L.J_ACT_FLEX], buf.JP[j, L.J_ACT_EXT] = robot.muscle_act[j]
        buf.JP[j, L.J_ACT_CYL] = robot.cylinder_act[j]
        # the piston's stroke spans the joint's range at the crank radius (actuator length = gear q)
        r, (q_lo, q_hi) = float(robot.act_gear[robot.cylinder_act[j]]), robot.joint_range[j]
        cyl = CylinderParams(area_m2=areas[j], circuit=int(P[L.CIRCUIT]), stroke_m=r * (q_hi - q_lo))
        cylinder_row(cyl, supply, valve, line, x0_m=r * q_lo, out=buf.JP[j, L.J_CYL_ROW:L.J_CYL_ROW + L.CP_SIZE])
        for s in range(2):
            k = 2 * j + s
            design = robot.muscles[k]
            bundle_row(design.fiber.scaled(1.0 / n), bundle, supply, valve, line, out=buf.MP[k, :L.M_EPS0])
            buf.MP[k, L.M_EPS0] = design.eps0
    buf.SB[:] = 0.0   # bundle states: step_bundle initialises them on its first call
    buf.S[:] = 0.0    # (and the cylinders' chamber states: step_cylinder initialises them)
    buf.fill_actuators(robot)   # each actuator's transmission: what the step reads and writes MjData through
    buf.S[L.S_LOG_CAP] = buf.LOG.shape[0]
    # the pump node starts charged: at its dead-head pressure, the pump running, nothing drawn
    P[L.PUMP_ON] = 1.0 if cfg.supply_kind == "pump" else 0.0
    P[L.PUMP_ROW0:L.PUMP_ROW0 + SUP.SP_SIZE] = 0.0
    if cfg.supply_kind == "pump":
        sp = SUP.supply_row(cfg.pump(), line, out=P[L.PUMP_ROW0:L.PUMP_ROW0 + SUP.SP_SIZE])
        s0 = L.s_sup()
        SUP.new_state(sp, out=buf.S[s0:s0 + SUP.SS_SIZE])
        buf.S[s0 + SUP.SS_SIZE + SUP.SA_SIZE] = buf.S[s0 + SUP.SS_P]
    buf.ACC[:] = 0.0
    buf.LOG[:] = 0.0   # the other scheme's columns are never written: no stale values
    buf.ADOT[:] = 0.0
    # the pressure states: the muscles' manifolds start at the return pressure, the
    # cylinders' pressure differences (and the muscles of a cylinder run) at 0
    buf.PSTATE[:] = 0.0
    if not is_cylinder(cfg.actuation):
        buf.PSTATE[robot.muscle_act.ravel()] = supply.tank_Pa


def _set_boom(buf: L.Buffers, m: mujoco.MjModel, robot: RobotModel, cycle: GaitCycle, cfg: RunConfig):
    """Free pitch: balance on, no boom moment. Locked: the boom's stiff spring-damper on rooty
    (set on `m`, the model MuJoCo integrates; damping implicitly) and balance off."""
    P = buf.P
    locked = cfg.boom_pitch == "locked"
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rooty")
    m.jnt_stiffness[jid] = balance.BOOM_K if locked else 0.0
    m.dof_damping[m.jnt_dofadr[jid]] = balance.BOOM_B if locked else 0.0
    P[L.BOOM_K], P[L.BOOM_B] = m.jnt_stiffness[jid], m.dof_damping[m.jnt_dofadr[jid]]
    P[L.BAL_ON] = 0.0 if locked else 1.0
    P[L.BAL_KP], P[L.BAL_KD] = balance.KP_TORSO, balance.KD_TORSO
    P[L.BAL_CD], P[L.BAL_CV] = balance.C_D, balance.C_V
    P[L.BAL_VNOM] = cycle.speed_m_s * cfg.speed_scale if math.isfinite(cycle.speed_m_s) else 0.0
    P[L.BAL_FMIN] = balance.F_STANCE_N
    hips = [j for j, jn in enumerate(JOINTS) if jn.startswith("hip")]
    P[L.BAL_TAU_MAX] = min(robot.margin * robot.sizing_torque_Nm[j] for j in hips) * cfg.supply_Pa / DESIGN_SUPPLY_PA


def initial_state(robot: RobotModel, d: mujoco.MjData, cycle: GaitCycle, cfg: RunConfig, hip_height: float):
    """Start on the reference at phase 0, moving at the gait's speed, feet on the floor."""
    m = robot.model
    mujoco.mj_resetData(m, d)
    q, qd, _ = cycle.sample(0.0, cfg.speed_scale)
    for j in range(6):
        d.qpos[robot.joint_qadr[j]] = q[j]
        d.qvel[robot.joint_dofadr[j]] = qd[j]
    v0 = cycle.speed_m_s * cfg.speed_scale if math.isfinite(cycle.speed_m_s) else 0.0
    # a generated gait's hip speed at phase 0 (gaits.generator.hip_advance)
    ripple, p0 = cycle.meta.get("hip_speed_ripple", 0.0), cycle.meta.get("hip_speed_peak_phase", 0.0)
    d.qvel[0] = v0 * (1.0 + ripple * math.cos(4.0 * math.pi * (0.0 - p0)))
    d.qpos[1] = hip_height - robot.torso_rest_z_m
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

