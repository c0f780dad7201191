"""Layout of the flat buffers shared by the compiled and the Python callbacks.

The callbacks see only float64 arrays (MuJoCo's own and these), so each slot has a
name here and nowhere else. `Buffers` owns them for the lifetime of one binding;
their addresses are what the compiled callbacks are built around.
"""
from __future__ import annotations

import numpy as np

# Scalars in P
DT, P_SUPPLY, P_TANK, SCHEME, N_FIBERS, BAND, TAU_VALVE, TABLE_N, RATE, PHASE0, USE_BIAS, NU = range(12)
LEG_BODY0 = 12   # 6 slots: body ids whose origin heights are logged (fall check)
TOUCH_ADR0 = 18  # 2 slots: sensordata address of the right and left foot touch sensors
NBODY = 20       # model.nbody: the poses of bodies 1 .. nbody-1 are logged (world excluded)
DROOP = 21       # supply pressure droop, Pa per m^3/s of total supply flow (0: ideal supply)
LINE_C = 22      # hydraulic line compliance per muscle, m^3/Pa (0: rigid lines)
BACKLASH0 = 23   # 6 slots: play between each joint and its encoder, rad (0: none)
# Balance (robot/balance.py) and the boom's pitch lock
BAL_ON = 29      # 1: the hips carry the torso (free pitch); 0: playback PD only
BAL_KP, BAL_KD = 30, 31   # torso pitch PD, N m/rad and N m s/rad
BAL_CD, BAL_CV = 32, 33   # swing-hip correction per m of position and per m/s of speed error (rad)
BAL_VNOM = 34    # the gait's forward speed, m/s
BOOM_K, BOOM_B = 35, 36   # the boom's pitch spring and damper (locked: stiff; free: 0), for its logged moment
BAL_FMIN = 37    # N: below this total foot force nothing is in stance (no torso control in flight)
BAL_TAU_MAX = 38  # N m: what one hip's actuators can give at supply pressure (torso first, then swing)
P_SIZE = 39
SCHEME_CYLINDER, SCHEME_MUSCLE = 0.0, 1.0

# Per joint (6 rows) in JP
J_QADR, J_DOFADR, J_KP, J_KD, J_ARM, J_CYL_AREA, J_ACT_FLEX, J_ACT_EXT, J_ACT_CYL = range(9)
JP_COLS = 9

# Per muscle (12 rows, 2*j + side) in MP: one fiber of the bundle
M_A, M_B, M_EIDEAL, M_R0, M_L0, M_ALPHA0, M_EPS0 = range(7)
M_FCOEF = 7       # 4 slots, polynomial in P
M_ECOEF = 11      # 4 slots
MP_COLS = 15
FIT_SLOTS = 4

# Gait table T (K rows): q_ref, qd_ref, tau_ff per joint
T_Q, T_QD, T_FF = 0, 6, 12
T_DREF = 18       # 2 slots: reference ankle x relative to the hip, right and left (m)
T_COLS = 20

# State S
S_STEP, S_LOG_BASE, S_LOG_CAP = 0, 1, 2
S_NACT = 3        # 12 slots
S_QSUP = 15       # total supply flow of the previous step (m^3/s), for the droop
S_QENC = 16       # 6 slots: encoder-side angle of each joint behind its backlash
S_SIZE = 22

# Ledger accumulators ACC (nu rows)
A_SUPPLY, A_THROTTLING, A_DELIVERED, A_MECH_POS, A_MECH_NEG, A_RETURNED = range(6)
ACC_COLS = 6
ACC_NAMES = ("supply", "throttling", "delivered", "mechanical_positive", "mechanical_negative", "returned")

# Log columns: one row per step
L_TIME, L_X, L_Z = 0, 1, 2
L_Q, L_QREF, L_QD, L_QDREF, L_TAU_DEM, L_TAU = 3, 9, 15, 21, 27, 33
L_ACT0 = 39       # then per actuator a: L_ACT0 + a * L_ACT_STRIDE + field
(LA_PRESSURE, LA_NACT, LA_FLOW, LA_SUPPLY, LA_THROTTLING, LA_DELIVERED, LA_RETURNED, LA_MECH,
 LA_FORCE) = range(9)
L_ACT_STRIDE = 9
LA_NAMES = ("pressure_Pa", "active_fibers", "flow_m3_s", "supply_power_W", "throttling_power_W",
            "delivered_power_W", "returned_power_W", "mechanical_power_W", "tension_N")


POSE_STRIDE = 7   # per body: xpos (3), xquat (4, wxyz as MuJoCo gives it)


LEDGER_COLS = 4   # running totals (J) of supply, throttling, delivered, mechanical_positive
# after the ledger: torso pitch (rad, + = forward), its rate (rad/s), the boom's pitch moment (N m)
LB_PITCH, LB_PITCH_RATE, LB_BOOM = range(3)
BALANCE_COLS = 3


def log_cols(nu: int, nbody: int) -> int:
    # actuators, z of the 6 leg-body origins (fall check), 2 foot forces, body poses, ledger, balance
    return L_ACT0 + nu * L_ACT_STRIDE + 6 + 2 + (nbody - 1) * POSE_STRIDE + LEDGER_COLS + BALANCE_COLS


def l_legz(nu: int) -> int:
    return L_ACT0 + nu * L_ACT_STRIDE


def l_touch(nu: int) -> int:
    return l_legz(nu) + 6


def l_pose(nu: int) -> int:
    """First column of body 1's pose; body b starts at l_pose + (b - 1) * POSE_STRIDE."""
    return l_touch(nu) + 2


def l_ledger(nu: int, nbody: int) -> int:
    """First of the LEDGER_COLS running ledger totals over all actuators (the other scheme's are 0)."""
    return l_pose(nu) + (nbody - 1) * POSE_STRIDE


def l_balance(nu: int, nbody: int) -> int:
    """First of the BALANCE_COLS columns (torso pitch, its rate, the boom's moment)."""
    return l_ledger(nu, nbody) + LEDGER_COLS


class Buffers:
    """The arrays one binding writes and reads; allocated once, refilled per run."""

    def __init__(self, nu: int, nbody: int, table_n: int = 400, log_cap: int = 2000):
        self.P = np.zeros(P_SIZE)
        self.JP = np.zeros((6, JP_COLS))
        self.MP = np.zeros((12, MP_COLS))
        self.T = np.zeros((table_n, T_COLS))
        self.S = np.zeros(S_SIZE)
        self.ACC = np.zeros((nu, ACC_COLS))
        self.FOUT = np.zeros(nu)
        self.ADOT = np.zeros(nu)
        self.LOG = np.zeros((log_cap, log_cols(nu, nbody)))
        self.S[S_LOG_CAP] = log_cap
        self.P[TABLE_N] = table_n
        self.P[NU] = nu
        self.P[NBODY] = nbody
