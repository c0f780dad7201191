"""Balance of a pitch-free torso: SIMBICON-style hip control, inside the compiled step.

Follows Yin, Loken and van de Panne, "SIMBICON: Simple Biped Locomotion Control",
ACM Trans. Graphics 26(3), 2007, on top of the gait playback (the playback still sets
every joint reference; knees and ankles track theirs unchanged):

- the swing hip tracks its reference as a thigh angle in the world frame (the
  reference is the thigh's angle to an upright trunk), so it does not follow the
  torso's wobble: hip target = q_ref + pitch + correction;
- foot placement feeds back on position and speed (SIMBICON's theta_d = theta_d0 +
  c_d d + c_v v), here on their errors against the reference, d - d_ref and v - v_nom,
  so that the nominal gait gets no correction: d is the hip's horizontal distance
  ahead of the stance ankle and v the hip's speed (the hip stands in for the COM:
  the 20 kg torso sits on it);
- the stance hip regulates the torso's world pitch: tau_torso = ff - kp pitch -
  kd rate and tau_stance = tau_torso - tau_swing (SIMBICON's tau_A = -tau_torso -
  tau_B, in this model's signs). In double support the torso's deficit is shared
  between the hips by the measured normal foot forces, which makes the hand-over
  smooth; in flight (no foot loaded) there is no torso control.

Signs: pitch (rooty) > 0 leans the torso forward; a hip torque tau > 0 (flexion, on
the thigh) acts on the torso as +tau about the pitch axis.

These functions (and their gain constants) are inlined into control_step
(robot/step_logic.py); its cache is keyed by the whole package's source
(actuators/jit_cache.py), so an edit here recompiles it.
"""
from __future__ import annotations

from mckibben_biped.actuators.kernels import jit_inline
from mckibben_biped.robot import layout as L

PITCH = 2   # qpos / qvel address of rooty (robot/model.py checks it)
HIPS = (0, 3)   # JOINTS indices of hip_r and hip_l

# Gains. Torso: about 10x the torso's own gravity stiffness (20 kg x 9.81 x 0.2 m =
# 39 N m/rad) and near critical damping for the torso's ~1.2 kg m^2 about the hip.
# Placement: SIMBICON's walking values are c_d 0 - 0.5 rad/m and c_v 0.2 - 0.5 rad s/m.
KP_TORSO = 600.0
KD_TORSO = 200.0
C_D = 0.0
C_V = 0.0
F_STANCE_N = 20.0   # above the touch sensor's noise, well below body weight
# Locked boom: a stiff rotational spring-damper on rooty. 1e5 N m/rad holds the robot's
# ~5.6 kg m^2 pitch inertia at a 0.05 s natural period (50 steps), near critical damping;
# a 40 N m moment tilts it 0.4 mrad.
BOOM_K = 1.0e5
BOOM_B = 1.5e3


@jit_inline
def balance_step(qpos, qvel, xpos, sdata, P, JP, T, S, TAU, LOG, row, log, i0, i1, w):
    """Replace the hips' torque demands in TAU by the balance law (nothing when it is off).

    i0, i1, w: this step's rows of the gait table T (layout.table_rows of its phase)."""
    if P[L.BAL_ON] == 0.0:
        return
    tau_r, tau_l = hip_torques(qpos, qvel, xpos, sdata, P, JP, T, S, i0, i1, w)
    TAU[0] = tau_r
    TAU[3] = tau_l
    if log:
        LOG[row, L.L_TAU_DEM + 0] = tau_r
        LOG[row, L.L_TAU_DEM + 3] = tau_l


@jit_inline
def balance_col(nact, nbody):
    """layout.l_balance inside compiled code (the same sum; a test checks they agree)."""
    return L.L_ACT0 + nact * L.L_ACT_STRIDE + 6 + 2 + (nbody - 1) * L.POSE_STRIDE + L.LEDGER_COLS


@jit_inline
def hip_torques(qpos, qvel, xpos, sdata, P, JP, T, S, i0, i1, w):
    """(tau_hip_r, tau_hip_l), N m, for a pitch-free torso; i0, i1, w: the gait table's rows."""
    rate = P[L.RATE]
    pitch = qpos[PITCH]
    omega = qvel[PITCH]
    f_r = sdata[int(P[L.TOUCH_ADR0])]
    f_l = sdata[int(P[L.TOUCH_ADR0 + 1])]
    tot = f_r + f_l
    w_r, w_l = 0.0, 0.0
    if tot > P[L.BAL_FMIN]:
        w_r, w_l = f_r / tot, f_l / tot
    corr = 0.0
    if w_r + w_l > 0.0:
        # hip ahead of the (load-weighted) stance ankle, against the reference's distance
        x_ank = w_r * xpos[int(P[L.LEG_BODY0 + 2]), 0] + w_l * xpos[int(P[L.LEG_BODY0 + 5]), 0]
        d = qpos[0] - x_ank
        d_ref = -(w_r * L.table_value(T, i0, i1, w, L.T_DREF) + w_l * L.table_value(T, i0, i1, w, L.T_DREF + 1))
        corr = P[L.BAL_CD] * (d - d_ref) + P[L.BAL_CV] * (qvel[0] - P[L.BAL_VNOM])
    tau_pd_r, ff_r = _hip_pd(qpos, qvel, P, JP, T, S, i0, i1, w, rate, 0, pitch, omega, (1.0 - w_r) * corr)
    tau_pd_l, ff_l = _hip_pd(qpos, qvel, P, JP, T, S, i0, i1, w, rate, 3, pitch, omega, (1.0 - w_l) * corr)
    torso = ff_r + ff_l - P[L.BAL_KP] * pitch - P[L.BAL_KD] * omega
    # Saturation: the hips can give +-tau_max each. The torso comes first: a swing demand
    # that would push the stance hip past its limit is cut back (in single support the
    # stance hip gives torso - swing, so the swing torque is kept within torso +- tau_max).
    tmax = P[L.BAL_TAU_MAX]
    torso = _clip(torso, 2.0 * tmax)
    tau_pd_r = _clip(tau_pd_r, tmax)
    tau_pd_l = _clip(tau_pd_l, tmax)
    if w_r > w_l:
        tau_pd_l = _clip(tau_pd_l - torso, tmax) + torso
    elif w_l > w_r:
        tau_pd_r = _clip(tau_pd_r - torso, tmax) + torso
    deficit = torso - (tau_pd_r + tau_pd_l)
    return tau_pd_r + w_r * deficit, tau_pd_l + w_l * deficit


@jit_inline
def _clip(x, lim):
    return lim if x > lim else (-lim if x < -lim else x)


@jit_inline
def _hip_pd(qpos, qvel, P, JP, T, S, i0, i1, w, rate, j, pitch, omega, corr):
    """PD + feedforward on hip j towards its reference thigh angle in the world frame."""
    q_ref = L.table_value(T, i0, i1, w, L.T_Q + j) + pitch + corr
    qd_ref = L.table_value(T, i0, i1, w, L.T_QD + j) * rate + omega
    ff = L.table_value(T, i0, i1, w, L.T_FF + j)
    q = qpos[int(JP[j, L.J_QADR])]
    qd = qvel[int(JP[j, L.J_DOFADR])]
    if P[L.BACKLASH0 + j] > 0.0:
        q = S[L.S_QENC + j]   # what the encoder reads behind its play (controller_step keeps it)
    return JP[j, L.J_KP] * (q_ref - q) + JP[j, L.J_KD] * (qd_ref - qd) + ff, ff


@jit_inline
def log_balance(LOG, row, c, qpos, qvel, P):
    """Torso pitch, its rate, and the moment the boom supplies (its spring-damper; 0 when free)."""
    pitch = qpos[PITCH]
    omega = qvel[PITCH]
    LOG[row, c + L.LB_PITCH] = pitch
    LOG[row, c + L.LB_PITCH_RATE] = omega
    LOG[row, c + L.LB_BOOM] = -(P[L.BOOM_K] * pitch + P[L.BOOM_B] * omega)
