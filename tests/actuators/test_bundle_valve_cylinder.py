"""Recruitment and switching, the orifice, both cylinder circuits on analytic cases, the
valve split with a charged return, and the ledger's closures (which must be able to fail)."""
import math

import numpy as np
import pytest

from mckibben_biped.actuators import bundle as B
from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.cylinder import (CIRCUIT_INDEPENDENT, CIRCUIT_SERVO4, CS_INIT, CS_PA, CS_PB,
                                               Cylinder, CylinderParams, cylinder_row, size_area, step_cylinder)
from mckibben_biped.actuators.cylinder import new_state as new_cyl_state
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.valve import LineParams, SupplyParams, ValveParams


def test_recruit_fewest_fibers_and_hysteresis():
    cap = 100.0
    assert K.recruit(150.0, cap, 0, 4, 0.1) == 2
    assert K.recruit(350.0, cap, 0, 4, 0.1) == 4
    assert K.recruit(950.0, cap, 0, 4, 0.1) == 4          # saturates at N
    # going down: 2 fibers would carry 195 N but not with 10 % to spare -> stay at 3
    assert K.recruit(195.0, cap, 3, 4, 0.1) == 3
    assert K.recruit(175.0, cap, 3, 4, 0.1) == 2
    assert K.recruit(175.0, cap, 3, 4, 0.0) == 2
    # the last fiber is released only once the demand has turned by 10 % of a fiber
    assert K.recruit(0.0, cap, 2, 4, 0.1) == 1
    assert K.recruit(-5.0, cap, 1, 4, 0.1) == 1
    assert K.recruit(-10.0, cap, 1, 4, 0.1) == 0
    assert K.recruit(-10.0, cap, 0, 4, 0.1) == 0


def test_orifice_hand_case():
    v = ValveParams()
    # Q = 0.61 * 20e-6 * sqrt(2 * 1e6 / 870) = 5.8490e-4 m^3/s
    assert v.flow(1e6, 20e-6) == pytest.approx(0.61 * 20e-6 * math.sqrt(2e6 / 870.0), rel=1e-12)
    assert v.flow(-1e6, 20e-6) == -v.flow(1e6, 20e-6)
    assert v.opening_for(v.flow(3e5, 7e-6), 3e5) == pytest.approx(7e-6, rel=1e-12)


@pytest.mark.parametrize("pt", [0.0, 3e5])
def test_valve_split_each_branch_from_its_own_drop(pt):
    ps, p = 2e6, 7e5
    s, mi, mo, r = K.valve_split(ps, pt, p, 1e-4)           # meter-in
    assert (s, mi, mo, r) == pytest.approx((ps * 1e-4, (ps - p) * 1e-4, 0.0, 0.0))
    s, mi, mo, r = K.valve_split(ps, pt, p, -2e-4)          # meter-out: nothing from the supply
    assert s == 0.0 and mi == 0.0
    assert mo == pytest.approx((p - pt) * 2e-4) and r == pytest.approx(pt * 2e-4)
    # what the chamber gave out (p |q|) is what the orifice and the return line took
    assert mo + r == pytest.approx(p * 2e-4, rel=1e-12)


def _cyl_row(circuit, area=1e-3, pt=0.0, beta=math.inf, stroke=0.5, tau=0.01):
    cyl = CylinderParams(area_m2=area, circuit=circuit, stroke_m=stroke)
    return cylinder_row(cyl, SupplyParams(supply_Pa=2e7, tank_Pa=pt), ValveParams(tau_s=tau),
                        LineParams(bulk_modulus_Pa=beta))


def _settled(circuit, dp, ps, pt):
    """A cylinder state whose chamber pressures already make dp (the valve has settled)."""
    st = new_cyl_state()
    st[CS_INIT] = 1.0
    if circuit == CIRCUIT_INDEPENDENT:
        st[CS_PA], st[CS_PB] = pt + max(dp, 0.0), pt + max(-dp, 0.0)
    else:
        st[CS_PA], st[CS_PB] = 0.5 * (ps + pt + dp), 0.5 * (ps + pt - dp)
    return st


def _cyl_run(circuit, force, v, area=1e-3, ps=2e7, pt=0.0, T=2.0, dt=1e-3, beta=math.inf):
    """Hold a constant force at a constant speed for T s through step_cylinder, the piston
    moving from mid-stroke (its chambers' volumes change, their pressures do not)."""
    acc, pw = np.zeros(LG.ACC_COLS), np.zeros(LG.W_SIZE)
    prm = _cyl_row(circuit, area, pt, beta)
    st = _settled(circuit, force / area, ps, pt)
    x = 0.25 - 0.5 * v * T
    for _ in range(int(round(T / dt))):
        f, _ = step_cylinder(prm, st, pw, force, x, v, ps, dt)
        LG.book(acc, pw, dt)
        acc[LG.A_MECH_MJ] += f * v * dt
        x += v * dt
    return LG.as_dict(acc)


@pytest.mark.parametrize("beta", [math.inf, 1.5e9])
@pytest.mark.parametrize("pt", [0.0, 5e5])
def test_cylinders_resistive_load_analytic(pt, beta):
    """Constant force 8 kN along the motion at 0.1 m/s for 2 s, area 1e-3 m^2, 20 MPa; rigid
    and compressible oil alike (at constant pressure the oil's compression does not change)."""
    area, ps, F, v, T = 1e-3, 2e7, 8e3, 0.1, 2.0
    for circuit in (CIRCUIT_SERVO4, CIRCUIT_INDEPENDENT):
        t = _cyl_run(circuit, F, v, area, ps, pt, T, beta=beta)
        assert t["supply"] == pytest.approx(ps * area * v * T, rel=1e-9)            # p_s A v T = 4000 J
        assert t["mechanical_applied"] == pytest.approx(F * v * T, rel=1e-9)
        assert t["returned"] == pytest.approx(pt * area * v * T, rel=1e-9, abs=1e-9)
        assert LG.closure_rel(t) < 1e-12
    ind = _cyl_run(CIRCUIT_INDEPENDENT, F, v, area, ps, pt, T, beta=beta)
    assert ind["meter_out_throttling"] == 0.0                                      # meter-out wide open
    assert ind["meter_in_throttling"] == pytest.approx((ps - pt - F / area) * area * v * T, rel=1e-9)
    srv = _cyl_run(CIRCUIT_SERVO4, F, v, area, ps, pt, T, beta=beta)
    # symmetric valve: equal drops on both orifices
    assert srv["meter_in_throttling"] == pytest.approx(srv["meter_out_throttling"], rel=1e-12)


@pytest.mark.parametrize("beta", [math.inf, 1.5e9])
@pytest.mark.parametrize("pt", [0.0, 5e5])
def test_cylinders_assisting_load_analytic(pt, beta):
    """The load drives the piston: force -8 kN against a motion of 0.1 m/s."""
    area, ps, F, v, T = 1e-3, 2e7, -8e3, 0.1, 2.0
    srv = _cyl_run(CIRCUIT_SERVO4, F, v, area, ps, pt, T, beta=beta)
    assert srv["supply"] == pytest.approx(ps * area * v * T, rel=1e-9)   # the 4-way valve still feeds it
    assert srv["meter_in_throttling"] + srv["meter_out_throttling"] == pytest.approx(
        (ps - pt) * area * v * T + abs(F) * v * T, rel=1e-9)
    ind = _cyl_run(CIRCUIT_INDEPENDENT, F, v, area, ps, pt, T, beta=beta)
    assert ind["supply"] - ind["charge"] == 0.0                           # nothing from the main supply
    assert ind["charge"] == pytest.approx(pt * area * v * T, rel=1e-9, abs=1e-12)   # refill from the return
    assert ind["meter_out_throttling"] == pytest.approx(abs(F) * v * T, rel=1e-9)
    assert ind["meter_in_throttling"] == 0.0
    for t in (srv, ind):
        assert LG.closure_rel(t) < 1e-12
        assert LG.mechanical_closure_rel(t) < 1e-12


def test_cylinder_servo4_supply_is_ps_a_abs_v_under_a_spring_damper():
    """p_s A integral |v| dt for a sinusoidal stroke under a spring-and-damper load."""
    ps, area = 2e6, size_area(2000.0, 2e6)
    assert area == pytest.approx(1.25 * 2000.0 / 2e6)
    cyl = Cylinder(CylinderParams(area_m2=area))
    X, w = 0.03, 2 * math.pi * 1.5
    n = 20000
    T = 2 * 2 * math.pi / w
    dt = T / n
    sup = 0.0
    for i in range(n):
        t = (i + 0.5) * dt
        x, v = X * math.sin(w * t), X * w * math.cos(w * t)
        sup += cyl.powers(30000.0 * x + 800.0 * v, v, ps)[0] * dt
    assert sup == pytest.approx(ps * area * 4 * X * 2, rel=1e-6)   # integral |v| over two periods = 8 X


def _pressurise_then_vent(circuit, beta, dt=1e-3, tau=0.01, ps=2e7, pt=5e5, dp1=1.2e7, T=0.3):
    """Piston held at mid-stroke; the force command steps to dp1 A for T s, then to 0 for T s.
    Returns the ledger of each half and the chamber volumes."""
    area = 1e-3
    prm = _cyl_row(circuit, area, pt, beta, stroke=0.5, tau=tau)
    st = _settled(circuit, 0.0, ps, pt)
    pw = np.zeros(LG.W_SIZE)
    halves, path = [], []
    for demand in (dp1 * area, 0.0):
        acc = np.zeros(LG.ACC_COLS)
        for _ in range(int(round(T / dt))):
            f, _ = step_cylinder(prm, st, pw, demand, 0.25, 0.0, ps, dt)
            LG.book(acc, pw, dt)
            path.append((st[CS_PA], st[CS_PB]))
        halves.append(LG.as_dict(acc))
    v_dead = CylinderParams(area_m2=area).dead_volume_m3()
    return halves, np.array(path), v_dead + area * 0.25


@pytest.mark.parametrize("dt", [1e-3, 1e-5])
def test_cylinder_compression_booked_and_given_back_on_a_pressurise_vent_cycle(dt):
    """Independent metering, piston held: chamber A goes from p_t to p_t + dp1 and back.
    The supply pays p_s V (p1 - p_t) / beta, exactly (the compression flows telescope); the
    oil stores V (p1^2 - p_t^2) / (2 beta); venting gives back no more than that (meter-out
    throttling and returned), and nothing is created over the cycle. At the robot's step
    (dt = 1 ms, tau = 10 ms) the booked store exceeds the exact one by at most the step's
    V dp^2 / (2 beta) sum; at 10 us they agree to 1e-3."""
    beta, ps, pt, tau = 1.5e9, 2e7, 5e5, 0.01
    (up, down), path, vol = _pressurise_then_vent(CIRCUIT_INDEPENDENT, beta, dt=dt, tau=tau, ps=ps, pt=pt)
    pa = np.concatenate([[pt], path[:, 0]])        # chamber A's pressure during each step
    n_up = len(pa) // 2
    p1 = pa[n_up - 1]                               # ... during the last pressurising step
    assert p1 == pytest.approx(pt + 1.2e7, rel=1e-9)  # 30 time constants: settled
    assert np.all(path[:, 1] == pt)                 # B stays at the return pressure throughout
    exact = 0.5 * vol * (p1 ** 2 - pt ** 2) / beta
    bias = 0.5 * vol * np.sum(np.diff(pa[:n_up]) ** 2) / beta   # sum of V dp^2 / (2 beta)
    assert up["supply"] == pytest.approx(ps * vol * (p1 - pt) / beta, rel=1e-12)
    assert up["delivered"] == 0.0 and up["mechanical_applied"] == 0.0
    assert exact <= up["compression"] <= exact + bias * (1 + 1e-9)
    # venting: the stored energy leaves through the meter-out valve into the return line
    out = down["meter_out_throttling"] + down["returned"]
    assert down["supply"] <= 1e-12 * up["supply"]   # (the last, settled rise of the first half)
    assert out == pytest.approx(-down["compression"], rel=1e-9)
    assert out <= exact * (1 + 1e-12)               # no more out than the oil held
    total = {k: up[k] + down[k] for k in up}
    assert total["compression"] >= -1e-12 * exact    # second law over the cycle: nothing created
    assert total["supply"] >= total["meter_in_throttling"] + out
    assert LG.closure_rel(total) < 1e-12
    if dt < 1e-4:
        assert up["compression"] == pytest.approx(exact, rel=1e-3)
        assert out == pytest.approx(exact, rel=1e-3)
    # rigid oil: the held piston draws nothing
    (r_up, r_down), _, _ = _pressurise_then_vent(CIRCUIT_INDEPENDENT, math.inf, dt=dt, tau=tau, ps=ps, pt=pt)
    assert r_up["supply"] == 0.0 and r_down["supply"] == 0.0 and r_up["compression"] == 0.0


def test_cylinder_servo4_compression_cycle():
    """4-way servo valve, piston held at mid-stroke (equal volumes): A rises from the mean
    (p_s + p_t)/2 by dp1/2 while B falls, then both return. Each rise is paid from the supply,
    each fall vented: the supply pays p_s V dp1 / beta in all, nothing is created."""
    beta, ps, pt = 1.5e9, 2e7, 5e5
    (up, down), path, vol = _pressurise_then_vent(CIRCUIT_SERVO4, beta, ps=ps, pt=pt)
    pm = 0.5 * (ps + pt)
    assert path[len(path) // 2 - 1, 0] == pytest.approx(pm + 6e6, rel=1e-9)
    assert path[-1, 0] == pytest.approx(pm, rel=1e-9) and path[-1, 1] == pytest.approx(pm, rel=1e-9)
    total = {k: up[k] + down[k] for k in up}
    assert total["supply"] == pytest.approx(ps * vol * 1.2e7 / beta, rel=1e-6)
    assert up["supply"] == pytest.approx(down["supply"], rel=1e-6)   # A's rise, then B's
    assert total["compression"] >= 0.0
    assert total["compression"] < 0.05 * ps * vol * 1.2e7 / beta
    assert LG.closure_rel(total) < 1e-12


@pytest.mark.parametrize("circuit", [CIRCUIT_SERVO4, CIRCUIT_INDEPENDENT])
def test_cylinder_compressible_ledger_on_a_sinusoidal_stroke(circuit):
    """A stroke x = X sin(wt) against a spring-and-damper load, compressible oil: the supply
    equals its terms (each its own drop x flow), the fluid work equals the applied work, and
    the booked compression is what the chambers hold at the end, V (p^2 - p_t^2) / (2 beta),
    up to the linear oil law's own second-order term (the oil that the displacement carries
    in or out at pressure p holds p^2 / (2 beta) per m^3, which p q_comp does not see): at
    most sum p^2 / (2 beta) |dV|. The supply differs from the rigid-oil run only by the
    compression flows (under 1 % here)."""
    area, ps, pt, beta = 1.5e-3, 2.07e6, 1.03e5, 1.5e9
    X, w, dt = 0.03, 2 * math.pi * 1.5, 1e-3
    res, ends = [], []
    for b in (beta, math.inf):
        prm = _cyl_row(circuit, area, pt, b, stroke=0.1)
        st, pw, acc = new_cyl_state(), np.zeros(LG.W_SIZE), np.zeros(LG.ACC_COLS)
        carried = 0.0
        for i in range(int(round(4 * 2 * math.pi / w / dt))):
            t = i * dt
            x, v = X * math.sin(w * t), X * w * math.cos(w * t)
            f, _ = step_cylinder(prm, st, pw, 30000.0 * x + 800.0 * v, 0.05 + x, v, ps, dt)
            LG.book(acc, pw, dt)
            acc[LG.A_MECH_MJ] += f * v * dt
            carried += 0.5 * (st[CS_PA] ** 2 + st[CS_PB] ** 2) / beta * area * abs(v) * dt
        res.append(LG.as_dict(acc))
        ends.append((st[CS_PA], st[CS_PB]))
    c, r = res
    assert LG.closure_rel(c) < 1e-12 and LG.mechanical_closure_rel(c) < 1e-12
    v_mid = CylinderParams(area_m2=area).dead_volume_m3() + area * 0.05   # both chambers at x = 0 again
    pa, pb = ends[0]
    held = 0.5 * v_mid * ((pa ** 2 - pt ** 2) + (pb ** 2 - pt ** 2)) / beta
    assert abs(c["compression"] - held) <= carried
    assert abs(c["compression"]) < 1e-4 * c["supply"]
    assert c["supply"] == pytest.approx(r["supply"], rel=1e-2)
    assert c["supply"] != r["supply"]
    assert c["mechanical_applied"] == r["mechanical_applied"]   # the force does not depend on beta


def test_supply_closure_fails_when_a_term_is_broken():
    t = _cyl_run(CIRCUIT_INDEPENDENT, -8e3, 0.1, pt=5e5)
    assert LG.closure_rel(t) < 1e-12
    broken = dict(t, meter_out_throttling=0.0)          # forget the orifice that held the load back
    assert LG.closure_rel(broken) > 0.1
    broken = dict(t, mechanical_applied=-t["mechanical_applied"])
    assert LG.mechanical_closure_rel(broken) > 1.0


def _bundle(n=4, t_sw=0.010, dwell=0.030, pt=0.0, band=0.1, filt=0.0):
    b = B.Bundle(B.BundleParams(n_fibers=n, switch_time_s=t_sw, min_dwell_s=dwell, hysteresis_band=band,
                                demand_filter_s=filt))
    return b.row(SupplyParams(supply_Pa=2e6, tank_Pa=pt), ValveParams(), LineParams())


def test_switching_limits_hold_for_a_chattering_demand():
    """A demand that jumps between two levels every 2 ms: the valves follow at most one
    change per dwell, each completing one switching time after its command."""
    prm = _bundle(filt=0.0)
    st, pw = B.new_state(), np.zeros(LG.W_SIZE)
    dt, eps, p = 1e-3, 0.1, 1e6
    cap = K.tuned_force_ab(2e6, eps, prm[B.BP_A], prm[B.BP_B], prm[B.BP_EIDEAL], prm[B.BP_FCOEF:B.BP_FCOEF + 4],
                           prm[B.BP_ECOEF:B.BP_ECOEF + 4])
    times, levels, cmds = [], [], []
    for i in range(2000):
        t = i * dt
        demand = (0.5 if (i // 2) % 2 else 2.5) * cap
        B.step_bundle(prm, st, pw, demand, eps, 0.0, p, t, dt, 2e6, 0.0)
        levels.append(st[B.BS_N_ACT])
        cmds.append((st[B.BS_N_CMD], st[B.BS_T_CMD]))
        times.append(t)
    levels = np.array(levels)
    ch = np.flatnonzero(np.diff(levels) != 0) + 1
    dwell = np.diff(np.array(times)[ch])
    assert dwell.min() >= 0.030 - 1e-9
    assert st[B.BS_MIN_DWELL] >= 0.030 - 1e-9
    assert levels[0] == 1                              # fiber 0 is on the proportional valve: at once
    assert st[B.BS_SWITCHES] == len(ch)               # every later change moves on/off valves
    assert len(ch) / 2.0 <= 1 / 0.030 + 1             # at most one change per dwell
    # the on/off fibers land one switching time after their command (t = 0)
    assert times[ch[0]] == pytest.approx(0.010, abs=1e-9) and levels[ch[0]] == 3


def test_dwell_shorter_than_switching_time_refused():
    with pytest.raises(InputError, match="min_dwell_s"):
        B.check_bundle(B.BundleParams(switch_time_s=0.02, min_dwell_s=0.01))
    with pytest.raises(InputError, match="n_fibers"):
        B.check_bundle(B.BundleParams(n_fibers=17))


def test_recruited_slack_fiber_pays_its_fill():
    """Vented return (p_t = 0): a fiber idle while the bundle shortens goes slack; when
    recruited it pays p_s times its missing volume (refill), nothing when p_t > 0."""
    for pt, expect_fill in ((0.0, True), (1e5, False)):
        prm = _bundle(n=2, t_sw=0.0, dwell=0.0, pt=pt)
        st, pw = B.new_state(), np.zeros(LG.W_SIZE)
        acc = np.zeros(LG.ACC_COLS)
        dt, l0 = 1e-3, prm[B.BP_L0]
        eps0, eps1 = 0.02, 0.12
        for i in range(200):   # shorten with one fiber carrying a small load
            eps = eps0 + (eps1 - eps0) * i / 199
            B.step_bundle(prm, st, pw, 10.0, eps, (eps1 - eps0) / 199 * l0 / dt, 1e5, i * dt, dt, 2e6, 0.0)
            LG.book(acc, pw, dt)
        before = acc[LG.A_REFILL]
        B.step_bundle(prm, st, pw, 1e9, eps1, 0.0, 1e5, 0.2, dt, 2e6, 0.0)   # call for both fibers
        LG.book(acc, pw, dt)
        fill = acc[LG.A_REFILL] - before
        r0, al = prm[B.BP_R0], prm[B.BP_ALPHA0]
        missing = K.volume(eps1, r0, l0, al) - K.volume(eps0, r0, l0, al)
        if expect_fill:
            assert fill == pytest.approx(2e6 * missing, rel=1e-9)
        else:
            assert fill == 0.0


@pytest.mark.parametrize("pt", [0.0, 1e5])
def test_bundle_compression_is_the_oil_energy_stored_and_given_back(pt):
    """At a fixed strain, recruit every fiber, pressurise to the supply, then vent: the
    compression term is the oil's stored energy V (p^2 - p_t^2) / (2 beta) at every step
    (booked at the step's mean pressure, not its start, which undercounted it by
    C dp^2 / 2 a step), and the supply pays exactly that plus the meter-in throttling."""
    prm = _bundle(n=4, t_sw=0.0, dwell=0.0, pt=pt)
    st, pw = B.new_state(), np.zeros(LG.W_SIZE)
    acc = np.zeros(LG.ACC_COLS)
    dt, eps, ps = 1e-3, 0.05, 2e6
    r0, l0, al = prm[B.BP_R0], prm[B.BP_L0], prm[B.BP_ALPHA0]
    c = 4 * K.volume(eps, r0, l0, al) / LineParams.bulk_modulus_Pa
    p = pt
    for i in range(300):
        _, pdot = B.step_bundle_commanded(prm, st, pw, ps, 4.0, eps, 0.0, p, i * dt, dt, ps, 0.0)
        LG.book(acc, pw, dt)
        p += pdot * dt
    stored = 0.5 * c * (p * p - pt * pt)
    assert p > 0.99 * ps
    assert acc[LG.A_COMPRESSION] == pytest.approx(stored, rel=1e-9)
    assert acc[LG.A_SUPPLY] == pytest.approx(acc[LG.A_COMPRESSION] + acc[LG.A_METER_IN], rel=1e-12)
    assert acc[LG.A_METER_IN] > 0.0
    for i in range(300, 600):   # vent: the proportional valve to the return, every fiber still in
        _, pdot = B.step_bundle_commanded(prm, st, pw, pt, 4.0, eps, 0.0, p, i * dt, dt, ps, 0.0)
        LG.book(acc, pw, dt)
        p += pdot * dt
    assert acc[LG.A_COMPRESSION] == pytest.approx(0.5 * c * (p * p - pt * pt), rel=1e-6, abs=1e-12)
    assert acc[LG.A_COMPRESSION] >= 0.0
