"""One control step: playback, PD + feedforward, allocation, recruitment, valve, ledger.

Written once as a numba function over flat arrays (robot/layout.py). The compiled
mjcb callbacks call it through pointers into MjData; the Python reference path calls
its interpreted twin `control_step.py_func` with the same arrays, so the two paths
differ only in how they reach the data. It writes the actuator forces and act
derivatives that the act_bias / act_dyn callbacks hand back to MuJoCo.
"""
from __future__ import annotations

import math

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.kernels import jit
from mckibben_biped.robot import balance as B, layout as L


@jit
def _table(T, n, phase, col):
    x = phase * n
    i = int(math.floor(x))
    w = x - i
    i0 = i % n
    i1 = (i + 1) % n
    return (1.0 - w) * T[i0, col] + w * T[i1, col]


@jit
def control_step(qpos, qvel, act, alen, avel, qbias, xpos, xquat, sdata, P, JP, MP, T, S, ACC, FOUT, ADOT, LOG):
    dt = P[L.DT]
    # A drooping supply (an effect the diagnosis looks for) loses pressure with the flow it
    # delivered on the previous step; an ideal supply has DROOP = 0.
    ps = P[L.P_SUPPLY] - P[L.DROOP] * S[L.S_QSUP]
    if ps < 0.1 * P[L.P_SUPPLY]:
        ps = 0.1 * P[L.P_SUPPLY]
    c_line = P[L.LINE_C]
    q_supply = 0.0
    pt = P[L.P_TANK]
    tau_v = P[L.TAU_VALVE]
    nu = int(P[L.NU])
    step = S[L.S_STEP]
    t = step * dt
    n_tab = int(P[L.TABLE_N])
    phase = P[L.PHASE0] + P[L.RATE] * t
    phase -= math.floor(phase)
    muscle = P[L.SCHEME] == L.SCHEME_MUSCLE
    nmax = int(P[L.N_FIBERS])
    band = P[L.BAND]
    row = int(step - S[L.S_LOG_BASE])
    log = 0 <= row < int(S[L.S_LOG_CAP])
    for a in range(nu):
        FOUT[a] = 0.0
        ADOT[a] = -act[a] / tau_v   # actuators of the other scheme stay vented
    if log:
        LOG[row, L.L_TIME] = t
        LOG[row, L.L_X] = qpos[0]
        LOG[row, L.L_Z] = qpos[1]
    # a pitch-free torso: the hips' torques come from the balance law (robot/balance.py)
    tau_hip_r, tau_hip_l = B.hip_torques(qpos, qvel, xpos, sdata, P, JP, T, phase)
    for j in range(6):
        qa = int(JP[j, L.J_QADR])
        da = int(JP[j, L.J_DOFADR])
        q_ref = _table(T, n_tab, phase, L.T_Q + j)
        qd_ref = _table(T, n_tab, phase, L.T_QD + j) * P[L.RATE]
        # What the controller (and the log) sees: the joint, or with backlash the encoder side of
        # a play of width b, which moves only when the joint pushes it (a play operator).
        q_meas, qd_meas = qpos[qa], qvel[da]
        b = P[L.BACKLASH0 + j]
        if b > 0.0:
            qe = q_meas if step == 0.0 else S[L.S_QENC + j]
            qe_new = qe
            if q_meas - qe > 0.5 * b:
                qe_new = q_meas - 0.5 * b
            elif qe - q_meas > 0.5 * b:
                qe_new = q_meas + 0.5 * b
            S[L.S_QENC + j] = qe_new
            qd_meas = (qe_new - qe) / dt if step > 0.0 else qd_meas
            q_meas = qe_new
        tau = JP[j, L.J_KP] * (q_ref - q_meas) + JP[j, L.J_KD] * (qd_ref - qd_meas) \
            + _table(T, n_tab, phase, L.T_FF + j)
        if P[L.BAL_ON] != 0.0 and (j == 0 or j == 3):
            tau = tau_hip_r if j == 0 else tau_hip_l
        if P[L.USE_BIAS] != 0.0:
            tau += qbias[da]
        r = JP[j, L.J_ARM]
        tau_out = 0.0
        if muscle:
            for s in range(2):
                k = 2 * j + s
                a = int(JP[j, L.J_ACT_FLEX + s])
                demand = (tau if s == 0 else -tau) / r
                eps = MP[k, L.M_EPS0] - alen[a] / MP[k, L.M_L0]
                v_short = -avel[a]
                fc = MP[k, L.M_FCOEF:L.M_FCOEF + L.FIT_SLOTS]
                ec = MP[k, L.M_ECOEF:L.M_ECOEF + L.FIT_SLOTS]
                ma, mb, me = MP[k, L.M_A], MP[k, L.M_B], MP[k, L.M_EIDEAL]
                cap = K.tuned_force_ab(ps, eps, ma, mb, me, fc, ec)
                n = K.recruit(demand, cap, int(S[L.S_NACT + k]), nmax, band)
                S[L.S_NACT + k] = n
                p_cmd = 0.0
                if n > 0:
                    p_cmd = K.pressure_for_force_ab(demand / n, eps, ma, mb, me, fc, ec, ps)
                p = act[a]
                ADOT[a] = (p_cmd - p) / tau_v
                tension = n * K.tuned_force_ab(p, eps, ma, mb, me, fc, ec)
                FOUT[a] = -tension   # a tendon actuator pulls with negative force
                q = n * K.dvolume_deps(eps, MP[k, L.M_R0], MP[k, L.M_L0], MP[k, L.M_ALPHA0]) \
                    * v_short / MP[k, L.M_L0]
                q += c_line * ADOT[a]   # a compliant line takes in C dp/dt besides the fibers' dV/dt
                if q > 0.0:
                    q_supply += q
                sw, tw, dw, rw = K.valve_powers(ps, pt, p, q)
                mech = tension * v_short
                tau_out += (r if s == 0 else -r) * tension
                _account(ACC, a, dt, sw, tw, dw, rw, mech)
                if log:
                    _log_act(LOG, row, a, p, n, q, sw, tw, dw, rw, mech, tension)
        else:
            a = int(JP[j, L.J_ACT_CYL])
            area = JP[j, L.J_CYL_AREA]
            dp_cmd = tau / (r * area)
            if dp_cmd > ps:
                dp_cmd = ps
            if dp_cmd < -ps:
                dp_cmd = -ps
            ADOT[a] = (dp_cmd - act[a]) / tau_v
            force = area * act[a]
            FOUT[a] = force
            v = avel[a]
            p_in, p_out, q = K.cylinder_meter_in(force, v, area)
            q_supply += q
            s1, t1, d1, r1 = K.valve_powers(ps, pt, p_in, q)
            s2, t2, d2, r2 = K.valve_powers(ps, pt, p_out, -q)
            mech = force * v
            tau_out += r * force
            _account(ACC, a, dt, s1 + s2, t1 + t2, d1 + d2, r1 + r2, mech)
            if log:
                _log_act(LOG, row, a, act[a], 1.0, q, s1 + s2, t1 + t2, d1 + d2, r1 + r2, mech, force)
        if log:
            LOG[row, L.L_Q + j] = q_meas
            LOG[row, L.L_QREF + j] = q_ref
            LOG[row, L.L_QD + j] = qd_meas
            LOG[row, L.L_QDREF + j] = qd_ref
            LOG[row, L.L_TAU_DEM + j] = tau
            LOG[row, L.L_TAU + j] = tau_out
    if log:
        base = L.L_ACT0 + nu * L.L_ACT_STRIDE
        for b in range(6):
            LOG[row, base + b] = xpos[int(P[L.LEG_BODY0 + b]), 2]
        for f in range(2):
            LOG[row, base + 6 + f] = sdata[int(P[L.TOUCH_ADR0 + f])]
        c = base + 8
        for b in range(1, int(P[L.NBODY])):
            for i in range(3):
                LOG[row, c + i] = xpos[b, i]
            for i in range(4):
                LOG[row, c + 3 + i] = xquat[b, i]
            c += L.POSE_STRIDE
        # the ledger so far, summed over actuators (those of the scheme not in use hold 0)
        for i, col in enumerate((L.A_SUPPLY, L.A_THROTTLING, L.A_DELIVERED, L.A_MECH_POS)):
            tot = 0.0
            for a in range(nu):
                tot += ACC[a, col]
            LOG[row, c + i] = tot
        B.log_balance(LOG, row, c + L.LEDGER_COLS, qpos, qvel, P)
    S[L.S_QSUP] = q_supply
    S[L.S_STEP] = step + 1.0


@jit
def _account(ACC, a, dt, sw, tw, dw, rw, mech):
    ACC[a, L.A_SUPPLY] += sw * dt
    ACC[a, L.A_THROTTLING] += tw * dt
    ACC[a, L.A_DELIVERED] += dw * dt
    ACC[a, L.A_RETURNED] += rw * dt
    if mech >= 0.0:
        ACC[a, L.A_MECH_POS] += mech * dt
    else:
        ACC[a, L.A_MECH_NEG] += mech * dt


@jit
def _log_act(LOG, row, a, p, n, q, sw, tw, dw, rw, mech, force):
    c = L.L_ACT0 + a * L.L_ACT_STRIDE
    LOG[row, c + L.LA_PRESSURE] = p
    LOG[row, c + L.LA_NACT] = n
    LOG[row, c + L.LA_FLOW] = q
    LOG[row, c + L.LA_SUPPLY] = sw
    LOG[row, c + L.LA_THROTTLING] = tw
    LOG[row, c + L.LA_DELIVERED] = dw
    LOG[row, c + L.LA_RETURNED] = rw
    LOG[row, c + L.LA_MECH] = mech
    LOG[row, c + L.LA_FORCE] = force
