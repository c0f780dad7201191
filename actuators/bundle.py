"""A variable-recruitment bundle of N identical fibers in parallel, all at one strain.

Component form: `BundleParams` (declared with `param`), the state record `BS_*` and the
compiled `step_bundle`, which the robot's step (robot/step_logic.py), the dynamometer
(actuators/dyno.py) and the tests all run. Its parameters travel as one float row laid
out by `BP_*`, filled by `bundle_row` from the parameter records, so the rig and the
robot cannot disagree on a setting.

The circuit of one bundle (README "Bundle manifold", "Recruitment"):
- one proportional valve feeds a manifold from the supply or drains it to the return;
  its pressure follows the command with the valve's time constant;
- fiber 0 sits on the proportional valve itself, which vents it to the return when the
  muscle idles (a single equivalent muscle is just that fiber: no on/off valve). Each of
  the other fibers has an on/off valve that connects it to the manifold (recruited) or to
  the return line (idle). A valve takes `switch_time_s` to complete a switch after it is
  commanded, and the controller holds on/off commands for at least `min_dwell_s`
  (>= the switching time), so the recruitment level cannot chatter faster than the
  valves can move: with `prompt_recruitment` (the default) each valve keeps its own;
  with the standard rule one dwell holds the bundle's whole level (see
  _recruit_command). Switch counts and dwells are those of the on/off valves;
- an idle fiber sits at the return pressure p_t. With p_t = 0 (vented) it cannot draw
  oil: when the bundle shortens it goes slack and keeps its oil volume (state per fiber);
  when recruited again it first pays its fill, p_s times the missing volume (`refill`).
  With a charged return (p_t > 0) it stays taut, draws oil from the return and pulls
  with the p_t tension;
- a recruited fiber's oil must be compressed to the manifold pressure: the supply pays
  p_s V (p - p_t) / beta, of which V (p^2 - p_t^2) / (2 beta) is stored and the rest
  throttled in the on/off valve (`switching_loss`); a fiber leaving the manifold vents its
  stored compression energy (also `switching_loss`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kernels as K
from . import ledger as LG
from .errors import InputError
from .fiber import Fiber, FiberParams
from .kernels import jit, jit_inline
from .params import check, param
from .valve import LineParams, SupplyParams, ValveParams

DEFAULT_BAND = 0.10   # drop a level only with 10 % of its capacity to spare (see README)
MAX_FIBERS = 16       # the one declaration of the fiber count's range (state rows hold this many)
FIT_SLOTS = 4         # cubic fits at most


@dataclass(frozen=True)
class BundleParams:
    """A bundle: the equivalent single muscle split into `n_fibers` of equal area.

    switch_time_s: 10 ms, a fast direct-acting 2/2 solenoid cartridge valve (response
    5-15 ms in catalogues); min_dwell_s: 30 ms, three switching times, so that a valve
    always finishes a switch and settles before the next command.
    """

    equivalent: FiberParams = field(default_factory=FiberParams)
    n_fibers: int = param(4, "fibers", 1, MAX_FIBERS, "fibers in parallel")
    hysteresis_band: float = param(DEFAULT_BAND, "1", 0.0, 0.9,
                                   "fraction of a level's capacity kept spare before de-recruiting", hi_open=True)
    switch_time_s: float = param(0.010, "s", 0.0, 0.2, "on/off fiber valve switching time")
    min_dwell_s: float = param(0.030, "s", 0.0, 1.0, "least time a recruitment command is held")
    demand_filter_s: float = param(0.030, "s", 0.0, 1.0,
                                   "time constant of the low-pass demand that recruitment decides on")
    prompt_recruitment: int = param(1, "1", 0, 1,
                                    "1: recruit on the demand's envelope (up at once, down with demand_filter_s) "
                                    "and hold each on/off valve's own command >= min_dwell_s")


def check_bundle(b: BundleParams, source: str | None = None) -> BundleParams:
    check(b, source)
    if not isinstance(b.n_fibers, (int, np.integer)):
        raise InputError("n_fibers", b.n_fibers, f"an integer in [1, {MAX_FIBERS}]", source)
    if b.min_dwell_s < b.switch_time_s:
        raise InputError("min_dwell_s", b.min_dwell_s, f">= switch_time_s = {b.switch_time_s:g} s", source,
                         "a valve must finish one switch before the next")
    return b


# Parameter row of one bundle (floats), shared by rig and robot.
(BP_A, BP_B, BP_EIDEAL, BP_R0, BP_L0, BP_ALPHA0, BP_N, BP_BAND, BP_T_SW, BP_DWELL, BP_KOIL, BP_P_TANK,
 BP_TAU, BP_V_SLIP, BP_T_FILT, BP_PS, BP_FMAX_PS, BP_EMAX_PS, BP_FMAX_PT, BP_EMAX_PT, BP_PROMPT) = range(21)
BP_FCOEF = 21   # the fits at the nominal supply and at the return are evaluated once, in bundle_row
BP_ECOEF = BP_FCOEF + FIT_SLOTS
# and so is k = eps_ideal / eps_max at both (kernels.tuned_force_fit_k): a division per bundle and step each
BP_KEPS_PS = BP_ECOEF + FIT_SLOTS
BP_KEPS_PT = BP_KEPS_PS + 1
BP_SIZE = BP_KEPS_PT + 1

# State row of one bundle. BS_T_CMD: the latest on/off command; BS_MIN_DWELL: the shortest
# time a level was held (prompt recruitment: any one on/off valve held a position);
# BS_DEMAND_F: the demand recruitment decides on.
BS_INIT, BS_N_CMD, BS_N_ACT, BS_T_CMD, BS_T_LAST, BS_MIN_DWELL, BS_SWITCHES, BS_DEMAND_F, BS_P_CMD = range(9)
BS_EPS0 = 9                          # MAX_FIBERS slots: each fiber's own strain (its oil volume V(eps_k))
BS_T_VALVE0 = BS_EPS0 + MAX_FIBERS   # MAX_FIBERS slots: when fiber k's on/off valve was last commanded
BS_SIZE = BS_T_VALVE0 + MAX_FIBERS
NEVER = -1e300                       # the command time of a valve never commanded


def bundle_row(fiber: FiberParams, b: BundleParams, supply: SupplyParams, valve: ValveParams,
               line: LineParams, out=None) -> np.ndarray:
    """The parameter row of a bundle of `b.n_fibers` fibers, each `fiber` (already 1/N of the area)."""
    row = np.zeros(BP_SIZE) if out is None else out
    row[:] = 0.0
    al = fiber.alpha0_rad
    a, bb = K.fiber_ab(al)
    row[[BP_A, BP_B, BP_EIDEAL, BP_R0, BP_L0, BP_ALPHA0]] = (a, bb, K.ideal_free_strain(al), fiber.r0_m,
                                                            fiber.l0_m, al)
    row[BP_N] = b.n_fibers
    row[BP_BAND] = b.hysteresis_band
    row[BP_T_SW] = b.switch_time_s
    row[BP_DWELL] = b.min_dwell_s
    row[BP_KOIL] = 0.0 if math.isinf(line.bulk_modulus_Pa) else 1.0 / line.bulk_modulus_Pa
    row[BP_P_TANK] = supply.tank_Pa
    row[BP_TAU] = valve.tau_s
    row[BP_V_SLIP] = fiber.friction_slip_m_s
    row[BP_T_FILT] = b.demand_filter_s
    row[BP_PROMPT] = b.prompt_recruitment
    fc, ec = fiber.blocked_force_fit.as_array(), fiber.free_strain_fit.as_array()
    if fc.size > FIT_SLOTS or ec.size > FIT_SLOTS:
        raise InputError("fit coefficients", max(fc.size, ec.size), f"<= {FIT_SLOTS} (cubic)")
    row[BP_FCOEF:BP_FCOEF + fc.size] = fc
    row[BP_ECOEF:BP_ECOEF + ec.size] = ec
    row[BP_PS] = supply.supply_Pa
    row[BP_FMAX_PS], row[BP_EMAX_PS] = fiber.blocked_force_fit(supply.supply_Pa), fiber.free_strain_fit(supply.supply_Pa)
    row[BP_FMAX_PT], row[BP_EMAX_PT] = fiber.blocked_force_fit(supply.tank_Pa), fiber.free_strain_fit(supply.tank_Pa)
    # the division the step would do, done once (IEEE in numpy too, so bit for bit; unused where eps_max <= 0)
    with np.errstate(all="ignore"):
        row[[BP_KEPS_PS, BP_KEPS_PT]] = row[BP_EIDEAL] / row[[BP_EMAX_PS, BP_EMAX_PT]]
    return row


def new_state(out=None) -> np.ndarray:
    st = np.zeros(BS_SIZE) if out is None else out
    st[:] = 0.0
    return st


@jit_inline
def _recruit_command(prm, st, demand, cap, t, dt):
    """Recruitment command with hysteresis (kernels.recruit); on/off valve moves held >= the dwell.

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
    tf = prm[BP_T_FILT]
    e = st[BS_DEMAND_F]
    if tf <= 0.0 or (prm[BP_PROMPT] != 0.0 and demand >= e):
        e = demand
    else:
        e += (demand - e) * (dt / (tf + dt))
    st[BS_DEMAND_F] = e
    n_des = K.recruit(e, cap, int(st[BS_N_CMD]), int(prm[BP_N]), prm[BP_BAND])
    _command_level(prm, st, n_des, t)


@jit_inline
def _command_level(prm, st, n_des, t):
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
    """_command_level with each on/off valve held >= the dwell: the valves up to where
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
def _switch_valves(prm, st, pw, eps, vol, p, ps, t, dt):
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
    _switch_valves(prm, st, pw, eps, vol, p, ps, t, dt)
    if commanded:
        _command_level(prm, st, int(n_command), t)
    else:
        if ps == prm[BP_PS]:   # the nominal supply: its fits were evaluated once
            cap = K.tuned_force_fit_k(prm[BP_FMAX_PS], prm[BP_EMAX_PS], prm[BP_KEPS_PS], eps, a, b)
        else:                  # a drooping supply
            cap = K.tuned_force_ab(ps, eps, a, b, me, fc, ec)
        _recruit_command(prm, st, demand, cap, t, dt)
    _switch_valves(prm, st, pw, eps, vol, p, ps, t, dt)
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


class Bundle:
    """A validated bundle with its fiber (1/N of the equivalent area); numpy-side helpers."""

    def __init__(self, params: BundleParams, source: str | None = None):
        check_bundle(params, source)
        self.p = params
        self.n = int(params.n_fibers)
        self.fiber = Fiber(params.equivalent.scaled(1.0 / self.n), source)

    def row(self, supply: SupplyParams, valve: ValveParams = ValveParams(), line: LineParams = LineParams()):
        return bundle_row(self.fiber.p, self.p, supply, valve, line)

    def capacity_per_fiber(self, eps, p_supply):
        f = self.fiber
        return K.tuned_force(p_supply, eps, f.p.r0_m, f.alpha0, f.fcoef, f.ecoef)
