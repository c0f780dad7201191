"""Prompt recruitment (BundleParams.prompt_recruitment): each on/off valve keeps its own dwell,
and the level is decided on the demand's envelope (it rises with the demand at once and falls
with the demand filter's time constant); the default rule for comparison."""
import math

import numpy as np
import pytest

from mckibben_biped.actuators import bundle as B
from mckibben_biped.actuators import bundle_valves as BV
from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.valve import LineParams, SupplyParams, ValveParams

DT, EPS, PS = 1e-3, 0.1, 2e6


def _row(filt, t_sw=0.010, dwell=0.030, n=4, prompt=1):
    b = B.Bundle(B.BundleParams(n_fibers=n, switch_time_s=t_sw, min_dwell_s=dwell, hysteresis_band=0.1,
                                demand_filter_s=filt, prompt_recruitment=prompt))
    return b.row(SupplyParams(supply_Pa=PS, tank_Pa=1e5), ValveParams(), LineParams())


def _cap(prm):
    return K.tuned_force_ab(PS, EPS, prm[B.BP_A], prm[B.BP_B], prm[B.BP_EIDEAL], prm[B.BP_FCOEF:B.BP_FCOEF + 4],
                            prm[B.BP_ECOEF:B.BP_ECOEF + 4])


def _levels(prm, demand_of_t, steps):
    """Active fibers at each 1 ms step of a demand history (N), the bundle held at one strain."""
    st, pw = B.new_state(), np.zeros(LG.W_SIZE)
    out = []
    for i in range(steps):
        t = i * DT
        B.step_bundle(prm, st, pw, demand_of_t(t), EPS, 0.0, 1.5e6, t, DT, PS, 0.0)
        out.append(int(st[B.BS_N_ACT]))
    return np.array(out), st


def test_a_second_rise_inside_the_dwell_moves_another_valve_at_once():
    # Two fibers asked at t = 0, four at 5 ms. Valve 1 was commanded at 0; valves 2 and 3 have
    # never moved, so their own dwell does not hold them: they land one switching time after
    # 5 ms. (With one dwell for the whole bundle they waited for 30 ms + 10 ms.)
    prm = _row(filt=0.0)
    cap = _cap(prm)
    lv, st = _levels(prm, lambda t: (1.5 if t < 0.005 - 1e-9 else 3.5) * cap, 60)
    assert lv[0] == 1                                   # fiber 0: the proportional valve, at once
    assert np.all(lv[1:10] == 1) and lv[10] == 2        # valve 1 lands at 10 ms
    assert np.all(lv[10:15] == 2) and np.all(lv[15:] == 4)
    assert st[B.BS_SWITCHES] == 2
    assert st[B.BS_MIN_DWELL] > 1e299                   # no valve has moved twice


def test_a_valve_is_not_reversed_inside_its_dwell():
    # Four fibers from t = 0, then a drop to one fiber's worth at 12 ms: every valve was
    # commanded at 0, so none closes before 30 ms; they are out one switching time later.
    prm = _row(filt=0.0)
    cap = _cap(prm)
    lv, st = _levels(prm, lambda t: (3.5 if t < 0.012 - 1e-9 else 0.5) * cap, 80)
    assert np.all(lv[10:40] == 4)
    assert np.all(lv[40:] == 1)
    assert st[B.BS_MIN_DWELL] == pytest.approx(0.030, abs=1e-9)


def test_envelope_recruits_a_rise_at_once_and_holds_through_a_dip():
    prm = _row(filt=0.030)
    cap = _cap(prm)

    def demand(t):
        if t < 0.050 - 1e-9:
            return 0.5 * cap        # one fiber
        if 0.100 - 1e-9 <= t < 0.105 - 1e-9:
            return -0.3 * cap       # a 5 ms dip, as the PD term rings at a foot contact
        if t >= 0.200 - 1e-9:
            return 0.5 * cap        # a lasting drop
        return 3.5 * cap            # four fibers

    lv, st = _levels(prm, demand, 400)
    # the rise at 50 ms is commanded in that step (no filter lag) and in one switching time later
    assert lv[59] == 1 and lv[60] == 4
    # the dip releases nothing: the envelope falls with 30 ms; a released valve could not return
    # before its dwell had passed
    assert np.all(lv[60:200] == 4)
    # a lasting drop (to 0.5 caps) releases the first fiber once the envelope has fallen to
    # 2.7 caps (three fibers with the 10 % band): 0.5 + 3.0 (30/31)^k <= 2.7 at k = 10 steps,
    # and the valve lands one switching time later
    k = 200 + np.flatnonzero(lv[200:] < 4)[0]
    assert k * DT == pytest.approx(0.200 + 0.010 + 0.010, abs=1.5e-3)
    assert lv[-1] == 1


def test_default_rule_stages_a_rise_by_the_bundle_dwell():
    # The same demand as the first case under the default rule: one dwell holds the whole
    # level, so four fibers wait for 30 ms after the first command, plus the switching time.
    prm = _row(filt=0.0, prompt=0)
    cap = _cap(prm)
    lv, _ = _levels(prm, lambda t: (1.5 if t < 0.005 - 1e-9 else 3.5) * cap, 60)
    assert lv[10] == 2 and np.all(lv[10:40] == 2) and lv[40] == 4


@pytest.mark.parametrize("prompt", [1, 0])
def test_nothing_commanded_and_nothing_wanted_moves_nothing(prompt):
    """The step leaves recruitment out for a bundle with no level commanded and a demand envelope
    <= 0 (an idle antagonist). That holds only if kernels.recruit gives 0 there whatever the
    capacity, and if commanding level 0 from 0 changes no slot of the state: both checked here."""
    prm = _row(0.030, prompt=prompt)
    for e in (0.0, -0.0, -1e-300, -3.0, -1e4, -math.inf):
        for cap in (_cap(prm), 1e-300, 1.0, 1e9, 0.0, -5.0, math.inf):
            assert K.recruit(e, cap, 0, 4, 0.1) == 0
    st, pw = B.new_state(), np.zeros(LG.W_SIZE)
    for i in range(400):   # two rises and falls, so the valves' command times are set
        demand = 2500.0 if i < 60 or 160 <= i < 220 else -1e4
        B.step_bundle(prm, st, pw, demand, EPS, 0.0, 1.5e6, i * DT, DT, PS, 0.0)
    assert st[B.BS_N_CMD] == 0.0 and st[B.BS_SWITCHES] > 0.0 and st[B.BS_DEMAND_F] < 0.0
    for t in (400 * DT, 1.0):
        before = st.copy()
        BV.command_level(prm, st, 0, t)
        assert np.array_equal(st, before)


def test_a_rise_after_an_idle_spell_recruits_at_once():
    """After many idle steps (the envelope below zero, recruitment left out) a demand that needs
    two fibers commands them in the same step, as from a fresh bundle."""
    prm = _row(0.030)
    st, pw = B.new_state(), np.zeros(LG.W_SIZE)
    for i in range(200):
        B.step_bundle(prm, st, pw, -50.0, EPS, 0.0, 1e5, i * DT, DT, PS, 0.0)
        assert st[B.BS_N_CMD] == 0.0 and st[B.BS_DEMAND_F] < 0.0
    fresh, pw2 = B.new_state(), np.zeros(LG.W_SIZE)
    B.step_bundle(prm, fresh, pw2, 1.5 * _cap(prm), EPS, 0.0, 1e5, 0.0, DT, PS, 0.0)
    B.step_bundle(prm, st, pw, 1.5 * _cap(prm), EPS, 0.0, 1e5, 200 * DT, DT, PS, 0.0)
    assert st[B.BS_N_CMD] == fresh[B.BS_N_CMD] == 2.0
