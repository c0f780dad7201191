"""A bundle's valves: the recruitment command (kernels.recruit, held >= the dwell), the on/off
valves that bring fibers to it one switching time later, and what a fiber pays when it joins
the manifold (its fill and its oil's compression) or leaves it (the compression vented).
actuators/bundle.py describes the circuit."""
from __future__ import annotations

from . import kernels as K
from . import ledger as LG
from .bundle_params import (BP_A, BP_B, BP_BAND, BP_DWELL, BP_KOIL, BP_L0, BP_N, BP_PROMPT, BP_P_TANK, BP_R0,
                            BP_T_FILT, BP_T_SW, BS_DEMAND_F, BS_EPS0, BS_MIN_DWELL, BS_N_ACT, BS_N_CMD,
                            BS_SWITCHES, BS_T_CMD, BS_T_LAST, BS_T_VALVE0, NEVER)
from .kernels import jit, jit_inline


@jit_inline
def recruit_command(prm, st, e, cap, t):
    """Recruitment command with hysteresis (kernels.recruit) on the demand e that recruitment decides
    on (demand_envelope); on/off valve moves held >= the dwell.

    Standard rule (prompt_recruitment=0): it decides on a low-pass copy of the demand
    (the PD term rings at every foot contact, and a valve that followed it would chatter),
    and one dwell holds the bundle's whole level. The pressure command follows the demand
    itself, so a fast rise is met by pressure (up to the supply) until the next fiber is in.

    Prompt recruitment (`prompt_recruitment`, the default): it decides on the demand's
    envelope, which rises with the demand at once and falls towards it with
    `demand_filter_s`, and each on/off valve keeps its own dwell. At once, because a fiber
    arrives only a switching time after its command while the manifold, at the supply
    pressure, cannot make up the difference: a low-passed rise adds its lag to the valve's.
    Slowly, because a fiber released on a dip of a few milliseconds cannot come back before
    its valve's dwell has passed. Per valve, because the dwell keeps a valve from being
    reversed before it has settled, and a rise that needs one more fiber need not wait on
    the valve the last switch moved. (At 1.5 m/s the standard rule left the recruited level
    below what the demand needed 16-31 % of the time and the robot fell; README, speed table.)

    Fiber 0 sits on the proportional valve (no on/off valve), so a command that only moves
    it between vented and pressurised needs no dwell."""
    n_des = K.recruit(e, cap, int(st[BS_N_CMD]), int(prm[BP_N]), prm[BP_BAND])
    command_level(prm, st, n_des, t)


@jit_inline
def demand_envelope(prm, st, demand, dt):
    """The demand recruitment decides on (recruit_command says why): the demand's envelope with
    prompt recruitment, its low-pass copy with the standard rule; kept in BS_DEMAND_F."""
    tf = prm[BP_T_FILT]
    e = st[BS_DEMAND_F]
    if tf <= 0.0 or (prm[BP_PROMPT] != 0.0 and demand >= e):
        e = demand
    else:
        e += (demand - e) * (dt / (tf + dt))
    st[BS_DEMAND_F] = e
    return e


@jit_inline
def command_level(prm, st, n_des, t):
    """Take a wanted recruitment level as the valves' command, holding on/off moves >= the dwell."""
    if prm[BP_PROMPT] != 0.0:
        _command_valves(prm, st, n_des, t)
        return
    n_cmd = int(st[BS_N_CMD])
    m_old = n_cmd - 1 if n_cmd > 1 else 0   # fibers on on/off valves
    m_new = n_des - 1 if n_des > 1 else 0
    if m_new == m_old:
        st[BS_N_CMD] = n_des
    elif t - st[BS_T_CMD] >= prm[BP_DWELL] - 1e-9:
        st[BS_N_CMD] = n_des
        st[BS_T_CMD] = t
    elif m_old == 0 and n_des >= 1:
        st[BS_N_CMD] = 1                     # the on/off move waits; fiber 0 need not


@jit_inline
def _nested_reach(st, m_from, m_to, t, wait):
    """How far the on/off valves can move from m_from towards m_to fibers in at t, when each
    valve must have waited `wait` since its own last command (BS_T_VALVE0). The levels are
    nested (fiber k is in only with fibers 1..k-1), so a rise goes from the lowest idle valve
    up and a fall from the top down, each stopping at the first valve still waiting."""
    m = m_from
    if m_to > m_from:
        for k in range(1 + m_from, 1 + m_to):
            if t - st[BS_T_VALVE0 + k] < wait:
                break
            m = k
    elif m_to < m_from:
        for k in range(m_from, m_to, -1):
            if t - st[BS_T_VALVE0 + k] < wait:
                break
            m = k - 1
    return m


@jit_inline
def _command_valves(prm, st, n_des, t):
    """command_level with each on/off valve held >= the dwell: the valves up to where
    _nested_reach stops are commanded."""
    n_cmd = int(st[BS_N_CMD])
    m_old = n_cmd - 1 if n_cmd > 1 else 0   # fibers on on/off valves
    m_new = n_des - 1 if n_des > 1 else 0
    m = _nested_reach(st, m_old, m_new, t, prm[BP_DWELL] - 1e-9)
    for k in range(1 + min(m, m_old), 1 + max(m, m_old)):
        _valve_commanded(st, k, t)
    if m > 0:
        st[BS_N_CMD] = 1 + m
    else:
        st[BS_N_CMD] = n_des if n_des <= 1 else 1   # an on/off move may wait; fiber 0 need not


@jit_inline
def _valve_commanded(st, k, t):
    """Fiber k's on/off valve is commanded to its other position at t (and completes the
    switch one switching time later, so the time between its commands is its dwell)."""
    last = st[BS_T_VALVE0 + k]
    if last > NEVER and t - last < st[BS_MIN_DWELL]:
        st[BS_MIN_DWELL] = t - last
    st[BS_T_VALVE0 + k] = t
    st[BS_T_CMD] = t


@jit
def _join(prm, st, pw, k, eps, vol, p, ps, dt):
    """Fiber k joins the manifold at p: it pays its fill if slack and its oil's compression."""
    pt, koil = prm[BP_P_TANK], prm[BP_KOIL]
    pc = p if p > pt else pt
    store = 0.5 * vol * (pc * pc - pt * pt) * koil   # compression energy of one fiber at p
    dv_fill = vol - K.volume_ab(st[BS_EPS0 + k], prm[BP_R0], prm[BP_L0], prm[BP_A], prm[BP_B])
    if dv_fill < 0.0:
        dv_fill = 0.0
    dv_comp = vol * (pc - pt) * koil
    pw[LG.W_SUPPLY] += ps * (dv_fill + dv_comp) / dt
    pw[LG.W_REFILL] += ps * dv_fill / dt
    pw[LG.W_SWITCHING] += (ps * dv_comp - store) / dt
    pw[LG.W_COMPRESSION] += store / dt
    st[BS_EPS0 + k] = eps


@jit
def _leave(prm, st, pw, k, eps, vol, p, dt):
    """Fiber k leaves the manifold for the return: its stored compression is vented."""
    pt, koil = prm[BP_P_TANK], prm[BP_KOIL]
    pc = p if p > pt else pt
    store = 0.5 * vol * (pc * pc - pt * pt) * koil
    pw[LG.W_SWITCHING] += store / dt
    pw[LG.W_COMPRESSION] -= store / dt
    st[BS_EPS0 + k] = eps


@jit_inline
def _move_fibers(prm, st, pw, m_from, m_to, eps, vol, p, ps, dt):
    """The on/off fibers m_from+1..m_to join (m_to > m_from) or m_to+1..m_from leave."""
    if m_to > m_from:
        for k in range(1 + m_from, 1 + m_to):
            _join(prm, st, pw, k, eps, vol, p, ps, dt)
    else:
        for k in range(1 + m_to, 1 + m_from):
            _leave(prm, st, pw, k, eps, vol, p, dt)


@jit_inline
def switch_valves(prm, st, pw, eps, vol, p, ps, t, dt):
    """Bring the active fibers to the command: fiber 0 at once (proportional valve), the
    on/off fibers one switching time after their command. Energy booked over this step."""
    n_act, n_cmd = int(st[BS_N_ACT]), int(st[BS_N_CMD])
    if n_act == n_cmd:
        return
    if n_cmd >= 1 and n_act == 0:
        _join(prm, st, pw, 0, eps, vol, p, ps, dt)
        n_act = 1
    m_act = n_act - 1 if n_act > 1 else 0
    m_cmd = n_cmd - 1 if n_cmd > 1 else 0
    if prm[BP_PROMPT] != 0.0:
        # each valve completes one switching time after its own command (nested commands
        # complete in their order)
        m_new = _nested_reach(st, m_act, m_cmd, t, prm[BP_T_SW] - 1e-9)
        if m_new != m_act:
            _move_fibers(prm, st, pw, m_act, m_new, eps, vol, p, ps, dt)
            n_act = 1 + m_new if n_act >= 1 else n_act
            st[BS_SWITCHES] += 1.0
    elif m_act != m_cmd and t - st[BS_T_CMD] >= prm[BP_T_SW] - 1e-9:
        _move_fibers(prm, st, pw, m_act, m_cmd, eps, vol, p, ps, dt)
        n_act = 1 + m_cmd if n_act >= 1 else n_act
        last = st[BS_T_LAST]
        if st[BS_SWITCHES] > 0.0 and t - last < st[BS_MIN_DWELL]:
            st[BS_MIN_DWELL] = t - last
        st[BS_T_LAST] = t
        st[BS_SWITCHES] += 1.0
    if n_cmd == 0 and n_act == 1:
        _leave(prm, st, pw, 0, eps, vol, p, dt)
        n_act = 0
    st[BS_N_ACT] = n_act
