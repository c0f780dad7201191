"""A bundle's compiled step (`step_bundle` and its two forms), which the robot's step
(robot/step_logic.py), the dynamometer (actuators/dyno.py) and the tests all run:
recruitment and valves (bundle_valves.py), the idle fibers, the pressure the recruited fibers
need (kernels.pressure_for_tension_s), the proportional valve's pressure rate, and this step's
powers for the ledger. actuators/bundle.py describes the circuit."""
from __future__ import annotations

import math

from . import kernels as K
from . import ledger as LG
from .bundle_params import (BP_A, BP_ALPHA0, BP_B, BP_ECOEF, BP_EIDEAL, BP_EMAX_PS, BP_EMAX_PT, BP_FCOEF,
                            BP_FMAX_PS, BP_FMAX_PT, BP_KEPS_PS, BP_KEPS_PT, BP_KOIL, BP_L0, BP_N, BP_PS,
                            BP_P_TANK, BP_R0, BP_TAU, BP_V_SLIP, BS_DEMAND_F, BS_EPS0, BS_INIT, BS_MIN_DWELL,
                            BS_N_ACT, BS_N_CMD, BS_P_CMD, BS_T_CMD, BS_T_VALVE0, FIT_SLOTS, NEVER)
from .bundle_valves import command_level, demand_envelope, recruit_command, switch_valves
from .kernels import jit, jit_inline


# Inlined into its callers (the robot's actuator step calls it, as step_bundle_signed, twelve
# times a step, and the step measured about 0.07 us of its ~2 us faster so); the same
# arithmetic, bit for bit.
@jit_inline
def step_bundle(prm, st, pw, demand, eps, v_short, p, t, dt, ps, c_line):
    """One step of a bundle at strain eps, shortening speed v_short (m/s), manifold pressure p.

    demand: the tension wanted (N); ps: the supply pressure now; c_line: line compliance.
    Writes this step's powers into pw (ledger.W_*); returns (tension N, dp/dt Pa/s) for the
    pressure state, which the caller integrates (MuJoCo's act, or the rig's Euler step).
    """
    return _step(prm, st, pw, demand, eps, v_short, K.friction_sign(v_short, prm[BP_V_SLIP]), p, t, dt, ps, c_line,
                 -1.0, 0.0)


@jit_inline
def step_bundle_signed(prm, st, pw, demand, eps, v_short, sgn, p, t, dt, ps, c_line):
    """step_bundle given its friction sign, sgn = kernels.friction_sign(v_short, v_slip): a caller
    that knows it already (an antagonist pair moves at exactly opposite speeds, and the sign is
    odd) passes it instead of paying for another tanh."""
    return _step(prm, st, pw, demand, eps, v_short, sgn, p, t, dt, ps, c_line, -1.0, 0.0)


@jit
def step_bundle_commanded(prm, st, pw, p_command, n_command, eps, v_short, p, t, dt, ps, c_line):
    """step_bundle driven by its valve commands instead of a tension demand.

    p_command: the proportional valve's pressure command (Pa, clipped to [p_t, ps]);
    n_command: the recruitment level (fibers, rounded and clipped to [0, N]), which goes to
    the on/off valves through the same dwell and switching time as a recruited level. The
    fluid, the idle fibers and every ledger term are those of step_bundle; with no fiber
    recruited the valve vents the manifold to the return, as it does there.
    """
    n = math.floor(n_command + 0.5)
    nmax = prm[BP_N]
    n = 0.0 if not n > 0.0 else (nmax if n > nmax else n)   # NaN -> 0
    pt = prm[BP_P_TANK]
    pc = pt if not p_command > pt else (ps if p_command > ps else p_command)
    return _step(prm, st, pw, 0.0, eps, v_short, K.friction_sign(v_short, prm[BP_V_SLIP]), p, t, dt, ps, c_line, n, pc)


@jit_inline
def _step(prm, st, pw, demand, eps, v_short, sgn, p, t, dt, ps, c_line, n_command, p_command):
    """step_bundle's body; sgn: the friction sign at v_short; n_command >= 0 selects the commanded
    form (no demand, no recruitment law)."""
    commanded = n_command >= 0.0
    nmax = int(prm[BP_N])
    a, b, me = prm[BP_A], prm[BP_B], prm[BP_EIDEAL]
    r0, l0, al = prm[BP_R0], prm[BP_L0], prm[BP_ALPHA0]
    pt = prm[BP_P_TANK]
    fc = prm[BP_FCOEF:BP_FCOEF + FIT_SLOTS]
    ec = prm[BP_ECOEF:BP_ECOEF + FIT_SLOTS]
    LG.clear_powers(pw)
    if st[BS_INIT] == 0.0:   # all fibers start idle and taut at this strain
        st[BS_INIT] = 1.0
        st[BS_T_CMD] = NEVER
        st[BS_MIN_DWELL] = 1e300
        st[BS_DEMAND_F] = demand
        for k in range(nmax):
            st[BS_EPS0 + k] = eps
            st[BS_T_VALVE0 + k] = NEVER
    vol = K.volume_ab(eps, r0, l0, a, b)
    # a pending switch completes before a new command is taken (dwell >= switching time
    # means it always has); with a zero switching time the new command switches at once
    switch_valves(prm, st, pw, eps, vol, p, ps, t, dt)
    if commanded:
        command_level(prm, st, int(n_command), t)
    else:
        e = demand_envelope(prm, st, demand, dt)
        # Nothing commanded and nothing wanted (an idle antagonist, most of a step's bundles):
        # kernels.recruit gives 0 whatever the capacity, and a level of 0 from 0 moves no valve,
        # so the capacity and the command are left out; the state is the same, bit for bit.
        if not (e <= 0.0 and st[BS_N_CMD] == 0.0):
            if ps == prm[BP_PS]:   # the nominal supply: its fits were evaluated once
                cap = K.tuned_force_fit_k(prm[BP_FMAX_PS], prm[BP_EMAX_PS], prm[BP_KEPS_PS], eps, a, b)
            else:                  # a drooping supply
                cap = K.tuned_force_ab(ps, eps, a, b, me, fc, ec)
            recruit_command(prm, st, e, cap, t)
    switch_valves(prm, st, pw, eps, vol, p, ps, t, dt)
    n = int(st[BS_N_ACT])
    deps_dt = v_short / l0
    dvde = K.dvolume_deps_ab(eps, r0, l0, a, b)
    # idle fibers: slack ones keep their oil; taut ones follow the bundle at p_t, drawing
    # oil from the charged return (booked as charge) or sending it there (returned)
    taut = 0
    for k in range(n, nmax):
        if pt > 0.0 or eps <= st[BS_EPS0 + k]:
            st[BS_EPS0 + k] = eps
            taut += 1
    t_idle, loss_idle, d_idle, ret_idle, chg = 0.0, 0.0, 0.0, 0.0, 0.0
    if pt > 0.0 and taut > 0:
        ft, gap_t = K.branch_tension_fit_k(pt, prm[BP_FMAX_PT], prm[BP_EMAX_PT], prm[BP_KEPS_PT], eps, sgn, r0, a, b)
        t_idle, loss_idle = taut * ft, taut * gap_t * sgn * v_short
        qi = taut * dvde * deps_dt
        d_idle = pt * qi
        if qi > 0.0:
            chg = pt * qi
        else:
            ret_idle = -pt * qi
    # the recruited fibers carry what the idle ones do not
    p_cmd = pt
    if n > 0 and commanded:
        p_cmd = p_command
    elif n > 0:
        p_cmd = K.pressure_for_tension_s((demand - t_idle) / n, eps, sgn, r0, a, b, me, fc, ec, ps, st[BS_P_CMD])
        if p_cmd > 0.0:
            st[BS_P_CMD] = p_cmd   # the next step's guess (kept through a pause in the demand)
        if p_cmd < pt:
            p_cmd = pt
    p_dot = (p_cmd - p) / prm[BP_TAU]
    tension, loss = t_idle, loss_idle
    # With none recruited, n f1 and its friction would add +0 for a finite f1: the same sums
    # (a non-finite manifold pressure still shows, in p_dot and the pressure state below).
    if n > 0:
        f1, gap1 = K.branch_tension(p, eps, sgn, r0, a, b, me, fc, ec)
        tension = n * f1 + t_idle
        loss = n * gap1 * sgn * v_short + loss_idle
    q_dv = n * dvde * deps_dt
    q_comp = (n * vol * prm[BP_KOIL] + c_line) * p_dot
    q = q_dv + q_comp
    s_w, mi, mo, ret = K.valve_split(ps, pt, p, q)
    # The oil's compression over this step, from p to p + p_dot dt, stores C p_dot dt times
    # their mean, not times p (C = q_comp / p_dot): booked at p, the oil would seem to give
    # back more than it took over a run. The difference, C (p_dot dt)^2 / 2 >= 0, is energy
    # the valve did not throttle; it leaves the active valve term, never making it negative.
    comp = p * q_comp
    extra = 0.5 * dt * p_dot * q_comp
    if q >= 0.0:
        extra = extra if extra < mi else (mi if mi > 0.0 else 0.0)
        mi -= extra
    else:
        extra = extra if extra < mo else (mo if mo > 0.0 else 0.0)
        mo -= extra
    comp += extra
    delivered = p * q_dv + d_idle
    ret += ret_idle
    pw[LG.W_CHARGE] += chg
    s_w += chg
    pw[LG.W_SUPPLY] += s_w
    pw[LG.W_METER_IN] += mi
    pw[LG.W_METER_OUT] += mo
    pw[LG.W_RETURNED] += ret
    pw[LG.W_DELIVERED] += delivered
    pw[LG.W_COMPRESSION] += comp
    pw[LG.W_FIBER_LOSS] += loss
    pw[LG.W_MECH] = tension * v_short
    pw[LG.W_FLOW] = q
    return tension, p_dot
