"""The pump supply (actuators/supply.py): the gas law, the relief valve, the compensator, and
the supply ledger closing on a rig run with a drooping pressure."""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from mckibben_biped.actuators import dyno, presets
from mckibben_biped.actuators import supply as S
from mckibben_biped.actuators.bundle import Bundle
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.ledger import closure_rel
from mckibben_biped.actuators.valve import LineParams


def _row(**kw):
    return S.supply_row(S.PumpSupplyParams(**kw), LineParams())


def _charge(prm, p_start, T, dt=1e-3, q_demand=0.0):
    st = np.array([p_start, 0.0])
    acc = np.zeros(S.SA_SIZE)
    path = [p_start]
    for _ in range(int(round(T / dt))):
        S.step_supply(prm, st, acc, q_demand, dt)
        path.append(st[S.SS_P])
    return S.totals(acc), np.array(path)


@pytest.mark.parametrize("n", [1.0, 1.4])
def test_stored_energy_is_the_gas_law_integral(n):
    """stored_energy (closed form) against a quadrature of (P - P_atm) dV over the gas law
    P = P0 (V0 / V)^n, plus the lines' V p^2 / (2 beta)."""
    prm = _row(polytropic_n=n, precharge_Pa=1.45e6, gas_volume_m3=1e-3, line_volume_m3=5e-4)
    P0, V0 = 1.45e6 + S.P_ATM_PA, 1e-3
    for p in (1.0e6, 1.6e6, 2.0e6, 2.2e6):
        v = S.gas_volume(prm, p)
        gas = quad(lambda V: P0 * (V0 / V) ** n - S.P_ATM_PA, v, V0, epsabs=0, epsrel=1e-12)[0] if p > 1.45e6 else 0.0
        line = 0.5 * 5e-4 * p * p / 1.5e9
        assert S.stored_energy(prm, p) == pytest.approx(gas + line, rel=1e-10), p


@pytest.mark.parametrize("n", [1.0, 1.4])
def test_accumulator_charged_by_the_pump_meets_the_gas_law(n):
    """Relief shut (cracking far above), no demand: the pump's Q T all goes into the gas,
    so P_end = P0 (V0 / (V0 - Q T))^n, and the energy booked is the gas law's to O(dp) a step."""
    Q, T, V0, p0 = 2e-4, 0.5, 1e-3, 1.45e6
    prm = _row(pump_flow_m3_s=Q, relief_crack_Pa=1e8, precharge_Pa=p0, gas_volume_m3=V0, polytropic_n=n,
               line_volume_m3=1e-9)
    t, path = _charge(prm, p0, T)
    P_end = (p0 + S.P_ATM_PA) * (V0 / (V0 - Q * T)) ** n
    assert path[-1] + S.P_ATM_PA == pytest.approx(P_end, rel=1e-6)
    exact = S.stored_energy(prm, path[-1]) - S.stored_energy(prm, p0)
    dv = np.diff([S.oil_volume(prm, p) for p in path])
    gap = float(np.sum(np.diff(path) * dv))        # the left sum's bound: sum dp dV
    assert exact - gap <= t["stored"] <= exact       # a rising pressure: the left sum is below
    assert t["stored"] == pytest.approx(exact, rel=2e-3)
    assert t["relief_loss"] == 0.0 and t["to_actuators"] == 0.0
    assert t["pump_shaft"] == pytest.approx(t["stored"], rel=1e-9)
    assert S.closure_rel(t) < 1e-9


def test_relief_opens_above_cracking_and_holds_the_pump_flow():
    """No demand: the pump fills the accumulator; the relief passes nothing while the node is at
    or below its cracking pressure, then settles at crack + override, passing all the pump flow."""
    prm = _row()
    crack, over, Q = prm[S.SP_CRACK], prm[S.SP_OVERRIDE], prm[S.SP_QMAX]
    st, acc = np.array([prm[S.SP_P0], 0.0]), np.zeros(S.SA_SIZE)
    for _ in range(2000):
        before = acc[S.SA_RELIEF]
        p1 = S.step_supply(prm, st, acc, 0.0, 1e-3)
        if p1 <= crack:
            assert acc[S.SA_RELIEF] == before
        else:
            assert acc[S.SA_RELIEF] > before
    assert st[S.SS_P] == pytest.approx(crack + over, rel=1e-6)
    assert S.relief_flow(prm, st[S.SS_P]) == pytest.approx(Q, rel=1e-5)
    assert S.steady_pressure(prm, 0.0) == pytest.approx(crack + over, rel=1e-9)
    t = S.totals(acc)
    assert t["relief_loss"] > 0.0 and S.closure_rel(t) < 1e-9
    # the deliberately broken ledger: forget the relief, and the closure fails
    assert S.closure_rel(dict(t, relief_loss=0.0)) > 0.1


def test_pressure_compensated_pump_holds_below_the_relief():
    """A compensator at 1.9 MPa (0.1 MPa band) under a 2.07 MPa relief: the pump cuts its own flow,
    the node settles at 2.0 MPa, and the relief never opens."""
    prm = _row(compensator_Pa=1.9e6)
    t, path = _charge(prm, prm[S.SP_P0], 3.0)
    assert path[-1] == pytest.approx(2.0e6, rel=1e-4)
    assert path.max() <= prm[S.SP_CRACK]
    assert t["relief_loss"] == 0.0 and S.closure_rel(t) < 1e-9
    assert S.pump_flow(prm, path[-1]) < 1e-3 * prm[S.SP_QMAX]


def test_precharge_above_the_relief_refused():
    with pytest.raises(InputError, match="precharge_Pa"):
        S.check_supply(S.PumpSupplyParams(precharge_Pa=3e6))
    with pytest.raises(InputError, match="polytropic_n"):
        S.check_supply(S.PumpSupplyParams(polytropic_n=2.0))


def _rig(pump):
    t, x, F = presets.SpringExample().profile()
    return dyno.run_profile(Bundle(presets.bundle_params(4)), x, F, t, presets.SUPPLY, pump=pump)


def test_supply_ledger_closes_on_a_rig_run_with_a_drooping_pressure():
    """The paper's spring on a 4-fiber bundle at 100 psi, fed by a pump smaller than the bundle's
    mean draw and a small accumulator: the supply pressure droops over the pull, the bundle is
    charged at it, and the pump's books close against the bundle's own supply term."""
    ps = presets.SUPPLY.supply_Pa
    pump = S.PumpSupplyParams(pump_flow_m3_s=3e-5, relief_crack_Pa=ps, relief_override_Pa=0.05 * ps,
                              precharge_Pa=0.7 * ps, gas_volume_m3=0.3e-3, line_volume_m3=1e-4)
    r = _rig(pump)
    ideal = _rig(None)
    t = r.supply
    p = r.series["supply_Pa"]
    assert p[0] == pytest.approx(1.05 * ps, rel=1e-6)          # charged: dead-head on the relief
    assert p.min() < 0.9 * ps                                    # it droops with the demand
    assert t["starved_s"] == 0.0
    assert S.closure_rel(t) < 1e-9
    # what the pump's node gave is what the bundle's ledger says it drew from the main supply
    assert t["to_actuators"] == pytest.approx(r.totals["supply"] - r.totals["charge"], rel=1e-9)
    assert closure_rel(r.totals) < 1e-9
    # second law: the pump gave at least what reached the bundle; the relief only takes
    assert t["pump_shaft"] >= t["to_actuators"] + t["stored"] - 1e-9
    assert t["relief_loss"] >= 0.0
    # the drooping supply charges every flow at its own, lower pressure
    assert r.totals["supply"] < ideal.totals["supply"]
    assert ideal.supply is None and np.all(ideal.series["supply_Pa"] == ps)


def test_oversized_pump_dumps_over_the_relief():
    """A pump four times the bundle's mean draw: the node stays near the relief, and most of the
    shaft energy goes over the relief valve. The books still close."""
    ps = presets.SUPPLY.supply_Pa
    pump = S.PumpSupplyParams(pump_flow_m3_s=2e-4, relief_crack_Pa=ps, relief_override_Pa=0.05 * ps,
                              precharge_Pa=0.7 * ps, gas_volume_m3=0.3e-3, line_volume_m3=1e-4)
    r = _rig(pump)
    t = r.supply
    assert S.closure_rel(t) < 1e-9
    assert t["relief_loss"] > t["to_actuators"]
    assert r.series["supply_Pa"].min() > 0.95 * ps
    assert S.closure_rel(dict(t, relief_loss=0.0)) > 0.1


@pytest.mark.parametrize("scheme", ["cylinder_independent", "bundle"])
def test_robot_on_the_pump_supply(scheme):
    """A short walk fed by the pump node: the node's books close, what it gave is what the
    actuators' ledger drew from the main supply, the pressure droops below its dead-head
    start, and the default run stays on the ideal source."""
    from mckibben_biped.robot import results
    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking
    s = results.summary(walking.walk(RunConfig(gait="walk", actuation=scheme, duration_s=2.0, supply_kind="pump")))
    pump = s["pump"]
    assert s["circuit"]["supply_kind"] == "pump" and not s["fell"]
    assert pump["supply_closure_rel"] < 1e-9
    assert pump["to_actuators_J"] == pytest.approx(s["supply_J"] - s["charge_J"], rel=1e-9)
    assert pump["pump_shaft_J"] >= pump["to_actuators_J"] + pump["stored_J"] - 1e-9
    assert pump["starved_s"] == 0.0
    assert pump["drawn_J"] == pytest.approx(pump["pump_shaft_J"] + s["charge_J"], rel=1e-12)
    ps = RunConfig.supply_Pa
    assert pump["pressure_min_Pa"] < ps                  # it droops with demand (compensator band: 5 %)
    assert pump["pressure_min_Pa"] > 0.8 * ps
    assert s["ledger_closure_rel"] < 1e-9 and s["mechanical_closure_rel"] <= 1e-6
    ideal = results.summary(walking.walk(RunConfig(gait="walk", actuation=scheme, duration_s=0.5)))
    assert "pump" not in ideal and ideal["circuit"]["supply_kind"] == "ideal"


def test_pump_supply_refused_with_the_droop_effect():
    from mckibben_biped.robot.run import RunConfig
    with pytest.raises(InputError, match="supply_droop_Pa_s_m3"):
        RunConfig(supply_kind="pump", supply_droop_Pa_s_m3=1e9).validate()
    with pytest.raises(InputError, match="--supply"):
        RunConfig(supply_kind="tank").validate()


def test_charge_pump_is_charged_at_the_pumps_efficiency(monkeypatch):
    """Every pump pays p Q / efficiency: at efficiency 0.8 the run's draw is the main pump's
    shaft plus the charge pump's p_t q / 0.8, the latter rebuilt here from the actuators'
    charge term (the ledger's p_t q), so the charge pump is not charged by another rule."""
    import dataclasses
    from mckibben_biped.robot import results
    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking
    ideal_pump = RunConfig.pump
    monkeypatch.setattr(RunConfig, "pump", lambda self: dataclasses.replace(ideal_pump(self), efficiency=0.8))
    s = results.summary(walking.walk(RunConfig(gait="walk", actuation="cylinder_independent", duration_s=0.5,
                                                   supply_kind="pump")))
    pump = s["pump"]
    assert s["charge_J"] > 0.0
    assert pump["charge_shaft_J"] == pytest.approx(s["charge_J"] / 0.8, rel=1e-12)
    assert pump["drawn_J"] == pytest.approx(pump["pump_shaft_J"] + s["charge_J"] / 0.8, rel=1e-12)
    # the main pump pays the same rule: its loss is a fifth of its shaft energy
    assert pump["pump_loss_J"] == pytest.approx(0.2 * pump["pump_shaft_J"], rel=1e-9)
