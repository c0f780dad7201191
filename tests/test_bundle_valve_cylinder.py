"""Recruitment, the orifice, the cylinder's analytic supply energy and the ledger balance."""
import math

import pytest

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.cylinder import Cylinder, CylinderParams, size_area
from mckibben_biped.actuators.ledger import Ledger, closure_rel
from mckibben_biped.actuators.valve import ValveParams


def test_recruit_fewest_fibers_and_hysteresis():
    cap = 100.0
    assert K.recruit(0.0, cap, 2, 4, 0.1) == 0
    assert K.recruit(150.0, cap, 0, 4, 0.1) == 2
    assert K.recruit(350.0, cap, 0, 4, 0.1) == 4
    assert K.recruit(950.0, cap, 0, 4, 0.1) == 4          # saturates at N
    # going down: 2 fibers would carry 195 N but not with 10 % to spare -> stay at 3
    assert K.recruit(195.0, cap, 3, 4, 0.1) == 3
    assert K.recruit(175.0, cap, 3, 4, 0.1) == 2
    assert K.recruit(175.0, cap, 3, 4, 0.0) == 2


def test_orifice_hand_case():
    v = ValveParams()
    # Q = 0.61 * 20e-6 * sqrt(2 * 1e6 / 870) = 5.8490e-4 m^3/s
    assert v.flow(1e6, 20e-6) == pytest.approx(0.61 * 20e-6 * math.sqrt(2e6 / 870.0), rel=1e-12)
    assert v.flow(-1e6, 20e-6) == -v.flow(1e6, 20e-6)
    assert v.opening_for(v.flow(3e5, 7e-6), 3e5) == pytest.approx(7e-6, rel=1e-12)


def test_cylinder_supply_energy_is_analytic():
    """p_s A integral |v| dt for a sinusoidal stroke under a spring-and-damper load."""
    ps, area = 2e6, size_area(2000.0, 2e6)
    assert area == pytest.approx(1.25 * 2000.0 / 2e6)
    cyl = Cylinder(CylinderParams(area_m2=area))
    X, w = 0.03, 2 * math.pi * 1.5
    n = 20000
    T = 2 * 2 * math.pi / w               # two periods
    dt = T / n
    led = Ledger()
    for i in range(n):
        t = (i + 0.5) * dt
        x, v = X * math.sin(w * t), X * w * math.cos(w * t)
        force = 30000.0 * x + 800.0 * v     # spring + damper: the load both drives and is driven
        p_in, p_out, q = cyl.step(force, v)
        led.add_port(dt, ps, 0.0, p_in, q)
        led.add_port(dt, ps, 0.0, p_out, -q)
        led.add_mechanical(dt, force, v)
    analytic = ps * area * 4 * X * 2        # integral |v| over two periods = 8 X
    assert led.totals["supply"] == pytest.approx(analytic, rel=1e-6)   # midpoint rule, 1e4 steps/period
    assert led.closure_rel() < 1e-12
    net_mech = led.totals["mechanical_positive"] + led.totals["mechanical_negative"]
    assert led.totals["delivered"] == pytest.approx(net_mech, rel=1e-9, abs=1e-9)
    assert led.totals["mechanical_positive"] <= led.totals["supply"]


def test_valve_power_split_closes_both_ways():
    for q in (1e-4, -2e-4, 0.0):
        s, t, d, r = K.valve_powers(2e6, 0.0, 7e5, q)
        assert s == pytest.approx(t + d, abs=1e-12)
        assert s >= 0 and t >= 0
    assert closure_rel({"supply": 10.0, "throttling": 6.0, "delivered": 4.0}) == 0.0
