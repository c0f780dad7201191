"""One control step, composed of separable compiled parts over flat arrays (robot/layout.py):

1. `mujoco_work`: the work of the generalized forces MuJoCo applied on the previous step,
   per joint, one step late: the torques that step handed over (kept in S) times that
   step's qvel, the velocity the fluid side computed them at (`applied_work`, the virtual
   work check), and times the qvel MuJoCo integrated them with, this step's
   (`integrated_work`); and the check that qfrc_applied at the joint dofs still holds them
   (nothing wrote there between the steps).
2. `actuator_kinematics`: each actuator's length and velocity from its transmission
   (layout.AP): a muscle's are its fixed tendon's (MjData.ten_length, ten_velocity), a
   cylinder's the joint's qpos and qvel times its gear; bit for bit what MuJoCo's own
   actuator_length and actuator_velocity were (tests/robot/test_hand_over.py).
3. `controller_step`: playback of the gait table, PD + feedforward -> joint torque demand
   (TAU), and the joint-side log; then `robot.balance.balance_step` replaces the hips'
   demands when the torso's pitch is free (SIMBICON-style balance).
4. `actuator_step`: per joint, allocation (torque / moment arm -> agonist tension demand),
   then the actuators' own component steps, the same ones the dynamometer runs:
   `actuators.bundle.step_bundle` (recruitment -> on/off valves -> proportional valve ->
   fibers; called as `step_bundle_signed`, its body given the friction sign, which an
   antagonist pair shares) or `actuators.cylinder.step_cylinder` (valve circuit -> piston),
   each followed by `actuators.ledger.book` (the ledger, an observer).
5. `hand_over`: the actuators' forces into MjData's qfrc_applied at the joints' dofs, and
   each joint's torque kept in S for the next step's mujoco_work.
6. `integrate_pressures`: the pressure states (layout.Buffers.PSTATE) take one explicit
   Euler step from the rates the components returned, p + dp/dt * dt, the same update
   MuJoCo applies to act, so moving the state out of act changes no result.

Every stage is inlined into control_step (kernels.jit_inline): each call would pass a dozen
arrays, seven words each, and the step measured 0.07-0.11 us faster inlined.

It runs as MuJoCo's one control callback (robot/binding.py). The run model has no MuJoCo
actuators (robot/model.py): the step hands the forces over as generalized forces, in
qfrc_applied, summed per dof exactly as MuJoCo summed moment x force into qfrc_actuator
(actuator order, from zero), so qacc is the same bit for bit (MuJoCo adds qfrc_applied and
qfrc_actuator into qfrc_smooth, and qfrc_actuator is zero with no actuators). The step owns
qfrc_applied at the six actuated joint dofs; the other dofs' entries are left as they are.
The compiled callback calls `control_step` through pointers into MjData; the
Python reference path calls its interpreted twin `control_step.py_func` with the same arrays.
"""
from __future__ import annotations

from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.bundle import BP_L0, BP_V_SLIP, BS_N_ACT, step_bundle_commanded, step_bundle_signed
from mckibben_biped.actuators.cylinder import CP_SIZE, CS_SIZE, step_cylinder
from mckibben_biped.actuators.supply import SA_SIZE, SP_SIZE, SS_P, SS_SIZE, demand_flow, step_supply
from mckibben_biped.actuators.kernels import jit, jit_inline
from mckibben_biped.robot import balance as B, layout as L


@jit_inline
def controller_step(qpos, qvel, qbias, P, JP, T, S, TAU, LOG, row, log, i0, i1, w):
    """Playback and PD + feedforward: the torque demand of each joint into TAU.

    i0, i1, w: this step's rows of the gait table T (layout.table_rows of its phase)."""
    dt = P[L.DT]
    step = S[L.S_STEP]
    for j in range(6):
        qa = int(JP[j, L.J_QADR])
        da = int(JP[j, L.J_DOFADR])
        q_ref = L.table_value(T, i0, i1, w, L.T_Q + j)
        qd_ref = L.table_value(T, i0, i1, w, L.T_QD + j) * P[L.RATE]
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
            + L.table_value(T, i0, i1, w, L.T_FF + j)
        if P[L.USE_BIAS] != 0.0:
            tau += qbias[da]
        TAU[j] = tau
        if log:
            LOG[row, L.L_Q + j] = q_meas
            LOG[row, L.L_QREF + j] = q_ref
            LOG[row, L.L_QD + j] = qd_meas
            LOG[row, L.L_QDREF + j] = qd_ref
            LOG[row, L.L_TAU_DEM + j] = tau


@jit_inline
def actuator_step(act, alen, avel, P, JP, MP, SB, S, PW, TAU, ACC, FOUT, ADOT, LOG, row, log):
    """Allocation and the actuators' component steps; returns the total supply flow (m^3/s).

    act: the pressure states (read only: integrate_pressures steps them from ADOT);
    FOUT: where each actuator's force (N) goes (layout.Buffers.FORCE, then hand_over)."""
    dt = P[L.DT]
    t = S[L.S_STEP] * dt
    # A drooping supply (an effect the diagnosis looks for) loses pressure with the flow it
    # delivered on the previous step; an ideal supply has DROOP = 0. With the pump node the
    # supply pressure is its state (layout.s_sup), advanced below by what the actuators drew.
    s_sup = L.s_sup()
    pumped = P[L.PUMP_ON] != 0.0
    if pumped:
        ps = S[s_sup + SS_P]
    else:
        ps = P[L.P_SUPPLY] - P[L.DROOP] * S[L.S_QSUP]
        if ps < 0.1 * P[L.P_SUPPLY]:
            ps = 0.1 * P[L.P_SUPPLY]
    q_demand = 0.0
    tau_v = P[L.TAU_VALVE]
    q_supply = 0.0
    for a in range(act.shape[0]):
        FOUT[a] = 0.0
        ADOT[a] = -act[a] / tau_v   # actuators of the other scheme stay vented
    muscle = P[L.SCHEME] == L.SCHEME_MUSCLE
    commanded = muscle and P[L.MUSCLE_CMD] != 0.0
    # The friction signs of the six pairs (their antagonists'), all taken before the bundles step:
    # six independent tanh calls overlap, where one inside each pair's step waited on its
    # speed and held the step up until it returned
    sg = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if muscle and not commanded:
        sg = (_ant_sign(0, JP, MP, TAU, avel), _ant_sign(1, JP, MP, TAU, avel), _ant_sign(2, JP, MP, TAU, avel),
              _ant_sign(3, JP, MP, TAU, avel), _ant_sign(4, JP, MP, TAU, avel), _ant_sign(5, JP, MP, TAU, avel))
    for j in range(6):
        r = JP[j, L.J_ARM]
        tau_out = 0.0
        if muscle:
            # Allocation: the agonist carries the torque plus whatever its antagonist pulls
            # (an idle bundle on a charged return, or fibers still in while its valves
            # switch), so the antagonist steps first and its actual tension is compensated.
            ag = 0 if TAU[j] >= 0.0 else 1
            need = abs(TAU[j]) / r
            t_ant = 0.0
            v_ant, vs_ant, sgn_ant = 0.0, 0.0, 0.0
            for order in range(2):
                s = 1 - ag if order == 0 else ag
                k = 2 * j + s
                a = int(JP[j, L.J_ACT_FLEX + s])
                demand = -need if order == 0 else need + t_ant
                prm = MP[k]
                eps = prm[L.M_EPS0] - alen[a] / prm[BP_L0]
                if commanded:   # valve commands from MP (the environment's muscle action): no allocation
                    demand = 0.0
                    tension, pdot = step_bundle_commanded(prm, SB[k], PW, prm[L.M_CMD_P], prm[L.M_CMD_N], eps,
                                                          -avel[a], act[a], t, dt, ps, P[L.LINE_C])
                else:
                    # the friction sign, tanh(v / v_slip), is odd and the pair's tendons move at exactly
                    # opposite speeds (fixed tendons of opposite coefficients): the agonist's is minus
                    # the antagonist's, bit for bit, without a second tanh
                    v, vs = -avel[a], prm[BP_V_SLIP]
                    if order == 0:
                        sgn = sg[j]
                    elif vs > 0.0 and vs == vs_ant and v == -v_ant:
                        sgn = -sgn_ant
                    else:
                        sgn = K.friction_sign(v, vs)
                    v_ant, vs_ant, sgn_ant = v, vs, sgn
                    tension, pdot = step_bundle_signed(prm, SB[k], PW, demand, eps, v, sgn, act[a], t, dt, ps,
                                                       P[L.LINE_C])
                if order == 0:
                    t_ant = tension
                ADOT[a] = pdot
                FOUT[a] = -tension   # a tendon actuator pulls with negative force
                tau_out += (r if s == 0 else -r) * tension
                q_supply += _finish(ACC[a], PW, dt, LOG, row, log, a, act[a], SB[k, BS_N_ACT], tension,
                                    demand, eps, -avel[a])
                if pumped:   # what the pump node delivers (the ideal source needs no sum)
                    q_demand += demand_flow(PW, ps)
        else:
            # the cylinder integrates its own chamber pressures (a state row in S); its pressure
            # state (act, integrated from ADOT) mirrors their difference, p_A - p_B, for observers
            a = int(JP[j, L.J_ACT_CYL])
            c0 = L.s_cyl() + j * CS_SIZE
            cs = S[c0:c0 + CS_SIZE]
            force, dpdot = step_cylinder(JP[j, L.J_CYL_ROW:L.J_CYL_ROW + CP_SIZE], cs, PW, TAU[j] / r, alen[a],
                                         avel[a], ps, dt)
            ADOT[a] = dpdot
            FOUT[a] = force
            tau_out += r * force
            q_supply += _finish(ACC[a], PW, dt, LOG, row, log, a, force / JP[j, L.J_CYL_AREA], 1.0, force,
                                TAU[j] / r, 0.0, avel[a])
            if pumped:
                q_demand += demand_flow(PW, ps)
        if log:
            LOG[row, L.L_TAU + j] = tau_out
    if pumped:
        p1 = step_supply(P[L.PUMP_ROW0:L.PUMP_ROW0 + SP_SIZE], S[s_sup:s_sup + SS_SIZE],
                         S[s_sup + SS_SIZE:s_sup + SS_SIZE + SA_SIZE], q_demand, dt)
        if p1 < S[s_sup + SS_SIZE + SA_SIZE]:
            S[s_sup + SS_SIZE + SA_SIZE] = p1
    return q_supply


@jit_inline
def _ant_sign(j, JP, MP, TAU, avel):
    """The friction sign of joint j's antagonist (the bundle that steps first: actuator_step)."""
    s = 1 if TAU[j] >= 0.0 else 0
    a = int(JP[j, L.J_ACT_FLEX + s])
    return K.friction_sign(-avel[a], MP[2 * j + s, BP_V_SLIP])


@jit_inline
def _finish(acc, PW, dt, LOG, row, log, a, p, n, force, demand, eps, v):
    """Book the step into the ledger, log it; return the supply flow it drew."""
    LG.book(acc, PW, dt)
    if log:
        c = L.L_ACT0 + a * L.L_ACT_STRIDE
        LOG[row, c + L.LA_PRESSURE] = p
        LOG[row, c + L.LA_NACT] = n
        LOG[row, c + L.LA_FLOW] = PW[LG.W_FLOW]
        LOG[row, c + L.LA_SUPPLY] = PW[LG.W_SUPPLY]
        LOG[row, c + L.LA_THROTTLING] = PW[LG.W_METER_IN] + PW[LG.W_METER_OUT]
        LOG[row, c + L.LA_METER_IN] = PW[LG.W_METER_IN]
        LOG[row, c + L.LA_METER_OUT] = PW[LG.W_METER_OUT]
        LOG[row, c + L.LA_DELIVERED] = PW[LG.W_DELIVERED]
        LOG[row, c + L.LA_FIBER_LOSS] = PW[LG.W_FIBER_LOSS]
        LOG[row, c + L.LA_RETURNED] = PW[LG.W_RETURNED]
        LOG[row, c + L.LA_MECH] = PW[LG.W_MECH]
        LOG[row, c + L.LA_FORCE] = force
        LOG[row, c + L.LA_DEMAND] = demand
        LOG[row, c + L.LA_STRAIN] = eps
        LOG[row, c + L.LA_VSHORT] = v
    q = PW[LG.W_FLOW]
    return q if q > 0.0 else 0.0


@jit_inline
def actuator_kinematics(qpos, qvel, tlen, tvel, AP, ALEN, AVEL):
    """Each actuator's length and velocity (m), as MuJoCo's transmission computed them: a
    tendon's length and velocity (gear 1), or the joint's angle and rate times the gear."""
    for a in range(AP.shape[0]):
        t = int(AP[a, L.AP_TENDON])
        if t >= 0:
            ALEN[a] = tlen[t]
            AVEL[a] = tvel[t]
        else:
            g = AP[a, L.AP_GEAR]
            ALEN[a] = qpos[int(AP[a, L.AP_QADR])] * g
            AVEL[a] = qvel[int(AP[a, L.AP_DOFADR])] * g


@jit_inline
def hand_over(FORCE, AP, JP, qfrc, S):
    """The forces to MuJoCo: at each actuated joint dof, the sum of moment x force over the
    actuators on it, from zero, in actuator order: MuJoCo's own sum for qfrc_actuator
    (moment' force), so that the same forces give the same qacc bit for bit. Every dof it adds
    into is zeroed first (robot/model._transmissions refuses a declaration on any dof but its
    own joint's, so these are the six joint dofs), and each joint's sum is kept in S_QFRC0:
    the next step books that (mujoco_work) and checks qfrc_applied still holds it."""
    for a in range(AP.shape[0]):
        qfrc[int(AP[a, L.AP_DOFADR])] = 0.0
    for a in range(AP.shape[0]):
        qfrc[int(AP[a, L.AP_DOFADR])] += AP[a, L.AP_MOMENT] * FORCE[a]
    for j in range(6):
        S[L.S_QFRC0 + j] = qfrc[int(JP[j, L.J_DOFADR])]


@jit_inline
def applied_work(P, JP, S, ACC):
    """Add to ACC's mechanical_applied the work of the generalized forces the last step handed
    over (S_QFRC0, which MuJoCo then applied) at each joint's qvel of that step (S_QVEL0):
    a joint's, not an actuator's (MuJoCo applies one force per dof), booked on the joint's
    first actuator of the scheme in use, its flexor or its cylinder, so that the joint's and
    the run's sums are the ledger's. Nothing before the first step."""
    if S[L.S_STEP] == 0.0:
        return
    dt = P[L.DT]
    col = L.J_ACT_FLEX if P[L.SCHEME] == L.SCHEME_MUSCLE else L.J_ACT_CYL
    for j in range(6):
        ACC[int(JP[j, col]), LG.A_MECH_MJ] += S[L.S_QFRC0 + j] * S[L.S_QVEL0 + j] * dt


@jit_inline
def integrated_work(qvel, P, JP, S, ACC):
    """Add to ACC's mechanical_integrated the work MuJoCo did with the generalized forces the
    last step handed over (S_QFRC0) along its path: its integrator (implicitfast in
    mjcf/biped.xml; Euler and implicit alike, the only ones robot/model.load accepts) updates
    positions as semi-implicit Euler does, moving each joint by qvel_{k+1} dt, the qvel it
    integrated, which is `qvel` now (the next step's start, or the end of the run), so the
    work is tau_k qvel_{k+1} dt = tau_k delta q, booked as applied_work books. The
    difference from mechanical_applied (tau_k qvel_k dt, the fluid side's velocity) is
    tau_k (qvel_{k+1} - qvel_k) dt, first order in dt: the explicit coupling's gap, half of
    which the body's kinetic energy takes (it takes the midpoint of the two works:
    actuators/ledger.py). Nothing before the first step."""
    if S[L.S_STEP] == 0.0:
        return
    dt = P[L.DT]
    col = L.J_ACT_FLEX if P[L.SCHEME] == L.SCHEME_MUSCLE else L.J_ACT_CYL
    for j in range(6):
        ACC[int(JP[j, col]), LG.A_MECH_INT] += S[L.S_QFRC0 + j] * qvel[int(JP[j, L.J_DOFADR])] * dt


@jit_inline
def mujoco_work(qfrc, qvel, P, JP, S, ACC):
    """The work of the previous step's forces, booked one step late: at the velocity the fluid
    side computed them at (applied_work) and at the velocity MuJoCo integrated them with
    (integrated_work); and the check that qfrc_applied at the joint dofs still holds what that
    step handed over: the step owns those entries, and a write between steps (which hand_over
    overwrites before MuJoCo applies it: the push would be lost unseen) counts a step in
    S_OVERWRITTEN, which the binding raises on (robot/binding.py)."""
    applied_work(P, JP, S, ACC)
    integrated_work(qvel, P, JP, S, ACC)
    changed = False
    for j in range(6):
        da = int(JP[j, L.J_DOFADR])
        if qfrc[da] != S[L.S_QFRC0 + j]:
            changed = True
        S[L.S_QVEL0 + j] = qvel[da]
    if changed and S[L.S_STEP] != 0.0:
        S[L.S_OVERWRITTEN] += 1.0


@jit_inline
def integrate_pressures(pstate, rate, dt):
    """Explicit Euler, written as MuJoCo's mj_advance writes act + act_dot * timestep."""
    for a in range(pstate.shape[0]):
        pstate[a] = pstate[a] + rate[a] * dt


@jit
def control_step(qpos, qvel, tlen, tvel, qbias, xpos, xquat, sdata, qfrc, P, JP, MP, SB, T, S, PW, TAU,
                 ACC, pstate, ADOT, AP, ALEN, AVEL, FORCE, LOG):
    """One step: MjData's arrays (qpos .. sdata read, qfrc_applied read, then written), then the buffers."""
    step = S[L.S_STEP]
    nact = int(P[L.NACT_SLOT])
    row = int(step - S[L.S_LOG_BASE])
    log = 0 <= row < int(S[L.S_LOG_CAP])
    mujoco_work(qfrc, qvel, P, JP, S, ACC)
    actuator_kinematics(qpos, qvel, tlen, tvel, AP, ALEN, AVEL)
    if log:
        LOG[row, L.L_TIME] = step * P[L.DT]
        LOG[row, L.L_X] = qpos[0]
        LOG[row, L.L_Z] = qpos[1]
    # playback: the phase of the gait cycle and its rows of the table T, found once for every column
    i0, i1, w = L.table_rows(L.phase_at(P, step), int(P[L.TABLE_N]))
    controller_step(qpos, qvel, qbias, P, JP, T, S, TAU, LOG, row, log, i0, i1, w)
    # a pitch-free torso: the hips' torques come from the balance law (robot/balance.py)
    B.balance_step(qpos, qvel, xpos, sdata, P, JP, T, S, TAU, LOG, row, log, i0, i1, w)
    S[L.S_QSUP] = actuator_step(pstate, ALEN, AVEL, P, JP, MP, SB, S, PW, TAU, ACC, FORCE, ADOT, LOG, row, log)
    hand_over(FORCE, AP, JP, qfrc, S)
    integrate_pressures(pstate, ADOT, P[L.DT])
    if log:
        _log_bodies(xpos, xquat, sdata, P, ACC, LOG, row, nact)
        B.log_balance(LOG, row, B.balance_col(nact, int(P[L.NBODY])), qpos, qvel, P)
    S[L.S_STEP] = step + 1.0


@jit_inline
def _log_bodies(xpos, xquat, sdata, P, ACC, LOG, row, nact):
    base = L.L_ACT0 + nact * L.L_ACT_STRIDE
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
    # four sums in one pass, each still in actuator order (the same rounding), so that their
    # additions overlap instead of each waiting on the one before
    t0, t1, t2, t3 = 0.0, 0.0, 0.0, 0.0
    for a in range(nact):
        t0 += ACC[a, L.A_SUPPLY]
        t1 += ACC[a, L.A_THROTTLING]
        t2 += ACC[a, L.A_DELIVERED]
        t3 += ACC[a, L.A_MECH_POS]
    LOG[row, c] = t0
    LOG[row, c + 1] = t1
    LOG[row, c + 2] = t2
    LOG[row, c + 3] = t3
