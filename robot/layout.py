"""Layout of the flat buffers shared by the compiled and the Python callbacks.

The callbacks see only float64 arrays (MuJoCo's own and these), so each slot has a
name here and nowhere else. `Buffers` owns them for the lifetime of one binding;
their addresses are what the compiled callbacks are built around.
"""
from __future__ import annotations

import math

import numpy as np

from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.bundle import BP_SIZE, BS_SIZE
from mckibben_biped.actuators.cylinder import CP_SIZE, CS_SIZE
from mckibben_biped.actuators.kernels import jit_inline
from mckibben_biped.actuators.supply import SA_SIZE, SP_SIZE, SS_SIZE

# Scalars in P
# NACT_SLOT: the actuator count the buffers were made for (NACT, below; the compiled step reads it here)
DT, P_SUPPLY, P_TANK, SCHEME, CIRCUIT, TAU_VALVE, TABLE_N, RATE, PHASE0, USE_BIAS, NACT_SLOT = range(11)
LEG_BODY0 = 11   # 6 slots: body ids whose origin heights are logged (fall check)
TOUCH_ADR0 = 17  # 2 slots: sensordata address of the right and left foot touch sensors
NBODY = 19       # model.nbody: the poses of bodies 1 .. nbody-1 are logged (world excluded)
DROOP = 20       # supply pressure droop, Pa per m^3/s of total supply flow (0: ideal supply)
LINE_C = 21      # hydraulic line compliance per muscle, m^3/Pa (0: rigid lines)
BACKLASH0 = 22   # 6 slots: play between each joint and its encoder, rad (0: none)
# Balance (robot/balance.py) and the boom's pitch lock
BAL_ON = 28      # 1: the hips carry the torso (free pitch); 0: playback PD only
BAL_KP, BAL_KD = 29, 30   # torso pitch PD, N m/rad and N m s/rad
BAL_CD, BAL_CV = 31, 32   # swing-hip correction per m of position and per m/s of speed error (rad)
BAL_VNOM = 33    # the gait's forward speed, m/s
BOOM_K, BOOM_B = 34, 35   # the boom's pitch spring and damper (locked: stiff; free: 0), for its logged moment
BAL_FMIN = 36    # N: below this total foot force nothing is in stance (no torso control in flight)
BAL_TAU_MAX = 37  # N m: what one hip's actuators can give at supply pressure (torso first, then swing)
# 1: each bundle takes its valve commands from MP[k, M_CMD_P] and MP[k, M_CMD_N] (the dm_control
# environment's muscle action) instead of the controller's torque through allocation; 0: off
MUSCLE_CMD = 38
PUMP_ON = 39      # 1: the supply is the pump node (actuators/supply.py), 0: the ideal source
PUMP_ROW0 = 40    # SP_SIZE slots: the pump node's parameter row (actuators/supply.SP_*)
P_SIZE = PUMP_ROW0 + SP_SIZE
SCHEME_CYLINDER, SCHEME_MUSCLE = 0.0, 1.0

# The package's actuators (robot/model.RobotModel.nact): 12 muscles and 6 cylinders, ids in the
# MJCF's declaration order. The run model has no MuJoCo actuator (m.nu = 0).
NACT = 18

# Per actuator (NACT rows) in AP: its transmission (robot/model._transmissions), from which the
# step computes its length and velocity and hands its force to MuJoCo (step_logic.hand_over)
AP_TENDON, AP_QADR, AP_DOFADR, AP_GEAR, AP_MOMENT = range(5)   # tendon id (-1: the joint's own)
AP_COLS = 5

# Per joint (6 rows) in JP
J_QADR, J_DOFADR, J_KP, J_KD, J_ARM, J_CYL_AREA, J_ACT_FLEX, J_ACT_EXT, J_ACT_CYL = range(9)
J_CYL_ROW = 9     # CP_SIZE slots: the joint's cylinder parameter row (actuators/cylinder.CP_*)
JP_COLS = J_CYL_ROW + CP_SIZE

# Per muscle (12 rows, 2*j + side) in MP: the bundle's parameter row (actuators/bundle.BP_*),
# then the muscle's strain at tendon length 0, then its valve commands when P[MUSCLE_CMD] is set:
# pressure (Pa) and recruitment level (fibers). Its state row in SB (actuators/bundle.BS_*).
M_EPS0 = BP_SIZE
M_CMD_P, M_CMD_N = BP_SIZE + 1, BP_SIZE + 2
MP_COLS = BP_SIZE + 3

# Gait table T (K rows): q_ref, qd_ref, tau_ff per joint
T_Q, T_QD, T_FF = 0, 6, 12
T_DREF = 18       # 2 slots: reference ankle x relative to the hip, right and left (m)
T_COLS = 20


@jit_inline
def phase_at(P, step):
    """The gait cycle's phase, in [0, 1), at control step `step` (a float count): the start
    phase plus the cycle rate times the time, wrapped."""
    phase = P[PHASE0] + P[RATE] * step * P[DT]
    return phase - math.floor(phase)


@jit_inline
def table_rows(phase, n):
    """(i0, i1, w): the rows of the periodic gait table T either side of phase (in [0, 1], a
    fraction of the cycle) and the weight of i1; a column's value is table_value. The same
    for every column of a step, so the step finds them once. phase in [0, 1] puts floor(phase n)
    in [0, n]: there the wrap is a compare, not the integer division of %, which gives the same row."""
    x = phase * n
    i = int(math.floor(x))
    w = x - i
    i0 = i if 0 <= i < n else i % n
    i1 = i0 + 1 if i0 + 1 < n else 0   # (i + 1) % n
    return i0, i1, w


@jit_inline
def table_value(T, i0, i1, w, col):
    """Column col of T at the rows from table_rows: linear between them."""
    return (1.0 - w) * T[i0, col] + w * T[i1, col]


# State S
S_STEP, S_LOG_BASE, S_LOG_CAP = 0, 1, 2
S_QSUP = 3        # total supply flow of the previous step (m^3/s), for the droop
S_QENC = 4        # 6 slots: encoder-side angle of each joint behind its backlash
S_REFUSED = 10    # steps the callback refused: MuJoCo called it with an MjData it is not bound to
S_QVEL0 = 11      # 6 slots: each joint's qvel at the previous step (the MuJoCo-side work)
S_QFRC0 = 17      # 6 slots: the generalized force the previous step handed over at each joint's dof
S_OVERWRITTEN = 23   # steps that found qfrc_applied at a joint dof changed since the last hand-over
# then 6 * CS_SIZE slots: each joint's cylinder state row (its chamber pressures), at s_cyl();
# then the pump node's state row (SS_SIZE), its ledger (SA_SIZE, J) and its least pressure (Pa)
# at s_sup() (unused with the ideal source)


@jit_inline   # compiled, so the step reads the same offsets as the Python side
def s_cyl() -> int:
    """First slot of joint 0's cylinder state row; joint j's starts at s_cyl() + j * CS_SIZE."""
    return S_OVERWRITTEN + 1


@jit_inline
def s_sup() -> int:
    """First slot of the pump node's state row; its ledger follows at + SS_SIZE, its least
    pressure at + SS_SIZE + SA_SIZE."""
    return s_cyl() + 6 * CS_SIZE


def s_size() -> int:
    return s_sup() + SS_SIZE + SA_SIZE + 1


# Ledger accumulators ACC (nact rows): actuators/ledger.A_* columns
A_SUPPLY, A_THROTTLING, A_DELIVERED, A_MECH_POS = LG.A_SUPPLY, LG.A_THROTTLING, LG.A_DELIVERED, LG.A_MECH_POS
ACC_COLS = LG.ACC_COLS
ACC_NAMES = LG.TERMS

# Log columns: one row per step
L_TIME, L_X, L_Z = 0, 1, 2
L_Q, L_QREF, L_QD, L_QDREF, L_TAU_DEM, L_TAU = 3, 9, 15, 21, 27, 33
L_ACT0 = 39       # then per actuator a: L_ACT0 + a * L_ACT_STRIDE + field
# demand_N, strain and shortening_velocity_m_s are what the actuator's component step was
# given, so a rig (actuators/dyno.run_profile) can replay one muscle exactly.
(LA_PRESSURE, LA_NACT, LA_FLOW, LA_SUPPLY, LA_THROTTLING, LA_DELIVERED, LA_RETURNED, LA_MECH,
 LA_FORCE, LA_METER_IN, LA_METER_OUT, LA_FIBER_LOSS, LA_DEMAND, LA_STRAIN, LA_VSHORT) = range(15)
L_ACT_STRIDE = 15
LA_NAMES = ("pressure_Pa", "active_fibers", "flow_m3_s", "supply_power_W", "throttling_power_W",
            "delivered_power_W", "returned_power_W", "mechanical_power_W", "tension_N",
            "meter_in_power_W", "meter_out_power_W", "fiber_loss_power_W", "demand_N", "strain",
            "shortening_velocity_m_s")


POSE_STRIDE = 7   # per body: xpos (3), xquat (4, wxyz as MuJoCo gives it)


LEDGER_COLS = 4   # running totals (J) of supply, throttling, delivered, mechanical_positive
# after the ledger: torso pitch (rad, + = forward), its rate (rad/s), the boom's pitch moment (N m)
LB_PITCH, LB_PITCH_RATE, LB_BOOM = range(3)
BALANCE_COLS = 3


def log_cols(nact: int, nbody: int) -> int:
    # actuators, z of the 6 leg-body origins (fall check), 2 foot forces, body poses, ledger, balance
    return L_ACT0 + nact * L_ACT_STRIDE + 6 + 2 + (nbody - 1) * POSE_STRIDE + LEDGER_COLS + BALANCE_COLS


def l_legz(nact: int) -> int:
    return L_ACT0 + nact * L_ACT_STRIDE


def l_touch(nact: int) -> int:
    return l_legz(nact) + 6


def l_pose(nact: int) -> int:
    """First column of body 1's pose; body b starts at l_pose + (b - 1) * POSE_STRIDE."""
    return l_touch(nact) + 2


def l_ledger(nact: int, nbody: int) -> int:
    """First of the LEDGER_COLS running ledger totals over all actuators (the other scheme's are 0)."""
    return l_pose(nact) + (nbody - 1) * POSE_STRIDE


def l_balance(nact: int, nbody: int) -> int:
    """First of the BALANCE_COLS columns (torso pitch, its rate, the boom's moment)."""
    return l_ledger(nact, nbody) + LEDGER_COLS


class Buffers:
    """The arrays one binding writes and reads; allocated once, refilled per run."""

    def __init__(self, nact: int, nbody: int, table_n: int = 400, log_cap: int = 2000):
        self.P = np.zeros(P_SIZE)
        self.JP = np.zeros((6, JP_COLS))
        self.MP = np.zeros((12, MP_COLS))
        self.SB = np.zeros((12, BS_SIZE))
        self.PW = np.zeros(LG.W_SIZE)     # one component step's powers (scratch)
        self.TAU = np.zeros(6)            # the controller's joint torque demand (scratch)
        self.T = np.zeros((table_n, T_COLS))
        self.S = np.zeros(s_size())
        self.ACC = np.zeros((nact, ACC_COLS))
        # Each actuator's pressure state (Pa): a bundle's manifold pressure, a cylinder's
        # pressure difference. The control step integrates it (explicit Euler, as MuJoCo
        # integrates act) from its rate ADOT (scratch).
        self.PSTATE = np.zeros(nact)
        self.ADOT = np.zeros(nact)
        # Each actuator's transmission (AP_*, filled from the robot model: fill_actuators), and
        # scratch of the step: its length and velocity (m) and the force it computed (N), which
        # the step hands to MjData's qfrc_applied (there are no MuJoCo actuators)
        self.AP = np.zeros((nact, AP_COLS))
        self.ALEN = np.zeros(nact)
        self.AVEL = np.zeros(nact)
        self.FORCE = np.zeros(nact)
        self.LOG = np.zeros((log_cap, log_cols(nact, nbody)))
        # The array the step logs into (LOG unless a run gives its own, `log_into`) and, for
        # the compiled step, its address and rows: a run's step writes its rows in place, with
        # no copy per chunk out of LOG.
        self.log = self.LOG
        self.LOG_AT = np.array([self.LOG.ctypes.data, log_cap], dtype=np.int64)
        self.S[S_LOG_CAP] = log_cap
        self.P[TABLE_N] = table_n
        self.P[NACT_SLOT] = nact
        self.P[NBODY] = nbody

    def fill_actuators(self, robot) -> None:
        """AP from the robot model's transmissions (robot/model.RobotModel.act_*)."""
        if robot.nact != self.AP.shape[0]:
            raise ValueError(f"buffers for {self.AP.shape[0]} actuators, the robot has {robot.nact}")
        self.AP[:, AP_TENDON] = robot.act_tendon
        self.AP[:, AP_QADR] = robot.act_qadr
        self.AP[:, AP_DOFADR] = robot.act_dofadr
        self.AP[:, AP_GEAR] = robot.act_gear
        self.AP[:, AP_MOMENT] = robot.act_moment

    def log_into(self, target: np.ndarray | None) -> None:
        """Log rows into `target` (a C-contiguous float64 array of LOG's columns) from now on,
        or into LOG again with None. The step writes target's row S_STEP - S_LOG_BASE, rows
        up to its length (S_LOG_CAP). The caller keeps target alive while it is logged into
        and calls log_into(None) before letting it go (Buffers holds a reference till then)."""
        t = self.LOG if target is None else target
        if t.dtype != np.float64 or t.ndim != 2 or t.shape[1] != self.LOG.shape[1] or not t.flags.c_contiguous:
            raise ValueError(f"log target must be a C-contiguous float64 array of {self.LOG.shape[1]} columns")
        self.log = t
        self.LOG_AT[0] = t.ctypes.data
        self.LOG_AT[1] = t.shape[0]
        self.S[S_LOG_CAP] = t.shape[0]
