"""The second law in the fiber, and energy balances that can fail (and do when broken)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mckibben_biped.actuators import energetics as E
from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.fiber import Fiber, FiberParams
from mckibben_biped.actuators.units import psi_to_Pa
from mckibben_biped.gaits import JOINTS, load_gait
from mckibben_biped.robot import results
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools import walking

FIB = Fiber(FiberParams())


def _cycle(p_mean, p_amp, phase, eps_mid, eps_amp, period, v_slip, n=4000):
    """One closed strain cycle under a pressure that swings with it: (fluid in, work out), J.

    Fluid in: int p dV (pantograph volume); work out: int T v_short dt (hysteretic tension)."""
    f = FIB
    t = (np.arange(n) + 0.5) * period / n
    dt = period / n
    w = 2 * math.pi / period
    eps = eps_mid + eps_amp * np.sin(w * t)
    deps = eps_amp * w * np.cos(w * t)
    p = np.maximum(p_mean + p_amp * np.sin(w * t + phase), 0.0)
    fluid = work = 0.0
    for i in range(n):
        tension, _ = K.hysteretic_tension(p[i], eps[i], deps[i] * f.p.l0_m, f.p.r0_m, f.alpha0, f.a, f.b,
                                          f.eps_ideal, f.fcoef, f.ecoef, v_slip)
        fluid += p[i] * K.dvolume_deps(eps[i], f.p.r0_m, f.p.l0_m, f.alpha0) * deps[i] * dt
        work += tension * deps[i] * f.p.l0_m * dt
    return fluid, work


@settings(max_examples=30, deadline=None)
@given(p_psi=st.floats(10.0, 380.0), swing=st.floats(0.0, 0.9), phase=st.floats(0.0, 2 * math.pi),
       eps_mid=st.floats(0.06, 0.18), eps_amp=st.floats(0.005, 0.05), period=st.floats(0.05, 5.0),
       v_slip=st.sampled_from([0.0, 0.005, 0.02, 0.1]))
def test_no_closed_fiber_cycle_returns_more_than_it_took(p_psi, swing, phase, eps_mid, eps_amp, period, v_slip):
    """Second law: over any closed strain cycle, at any pressure history and speed, the work
    the fiber gives is at most the fluid energy it took; the difference is its friction."""
    p = psi_to_Pa(p_psi)
    fluid, work = _cycle(p, swing * p, phase, eps_mid, eps_amp, period, v_slip)
    scale = p * FIB.p.r0_m ** 2 * FIB.p.l0_m * eps_amp
    assert work <= fluid + 1e-9 * scale


@pytest.mark.parametrize("p_psi", [25.0, 100.0, 300.0])
@pytest.mark.parametrize("period", [0.2, 2.0])
def test_constant_pressure_cycle_dissipates_its_friction(p_psi, period):
    """At constant pressure p dV sums to 0 over a closed cycle, so the work is minus the
    friction: negative, and near 2 x the mean friction force x the stroke in the Coulomb limit."""
    p = psi_to_Pa(p_psi)
    fluid, work = _cycle(p, 0.0, 0.0, 0.12, 0.04, period, 0.0)
    assert abs(fluid) < 1e-6 * abs(work)
    assert work < 0.0
    eps = np.linspace(0.08, 0.16, 201)
    gap = np.array([K.ideal_force(p, e, FIB.p.r0_m, FIB.alpha0) - K.tuned_force(p, e, FIB.p.r0_m, FIB.alpha0,
                                                                              FIB.fcoef, FIB.ecoef) for e in eps])
    # friction work over the loop: 2 x int F_fr dx over the stroke (there and back)
    assert -work == pytest.approx(2 * np.trapezoid(gap, eps * FIB.p.l0_m), rel=2e-3)


def test_tension_branches_bracket_virtual_work():
    """Shortening: the tuned fit (below virtual work); stretching: above it; both >= 0."""
    f = FIB
    for p in (psi_to_Pa(20.0), psi_to_Pa(200.0)):
        for e in (0.02, 0.12, 0.22):
            vw = K.ideal_force(p, e, f.p.r0_m, f.alpha0)
            short = f.tension(p, e, 0.5)[0]
            long_ = f.tension(p, e, -0.5)[0]
            assert 0.0 <= short <= vw <= long_
            assert float(f.tension(p, e, 1.0)[0]) == pytest.approx(float(f.force(p, e)), rel=1e-3)   # tanh(50)


def test_energetics_reports_the_robot_fibers_ldpe_efficiency():
    c = E.comparison()
    r = c["robot_fiber_hydraulic"]
    assert 0.0 < r["efficiency"] < c["efficiency"]["hydraulic_ldpe"] <= 1.0
    assert r["closure_rel"] < 1e-6
    # Regression: 0.681 at 75 psi from this fiber (kF = 0.85, free strain 0.275 at 75 psi; the
    # gap to virtual work is braid friction). Tolerance 1e-3: quadrature on 4001 points.
    assert r["efficiency"] == pytest.approx(0.681, abs=1e-3)


@pytest.mark.parametrize("tank_psi", [0.0, 50.0])
def test_walk_balances_close_with_any_return_pressure(tank_psi):
    s = results.summary(walking.walk(RunConfig(actuation="bundle", duration_s=3.0, tank_Pa=psi_to_Pa(tank_psi))))
    assert not s["fell"]
    assert s["ledger_closure_rel"] < 1e-6
    assert s["mechanical_closure_rel"] <= 1e-6
    assert s["returned_J"] >= 0.0
    if tank_psi == 0.0:
        assert s["refill_J"] > 0.0 and s["charge_J"] == 0.0 and s["returned_J"] == 0.0
    else:
        assert s["charge_J"] > 0.0 and s["returned_J"] > 0.0


def test_balance_fails_when_mujoco_applies_another_force():
    """Break one term on purpose: after each control step the knees' generalized forces are cut
    by a fifth before MuJoCo applies them, so MuJoCo applies less than the fluid side computes.
    Cut in qfrc_applied alone, the next step finds qfrc_applied changed and the run stops with
    BindingError (the step owns those entries). Cut in the torques the step kept for its
    booking too (so the owner check passes), the mechanical closure (fluid side against the
    work of the handed-over torques x qvel) and the supply closure must both see it; the same
    run untouched closes."""
    from mckibben_biped.robot import layout as L
    from mckibben_biped.robot.binding import BindingError
    from mckibben_biped.robot.run import Runner
    from mckibben_biped.robot.model import load
    cfg = RunConfig(actuation="bundle", duration_s=1.0, compiled=False)
    r = Runner(load(), compiled=False)
    honest = results.summary(r.run(load_gait("walk"), cfg))
    assert honest["mechanical_closure_rel"] < 1e-9 and honest["ledger_closure_rel"] < 1e-9
    step = r.binding._installed
    kj = [j for j, jn in enumerate(JOINTS) if jn.startswith("knee")]
    knees = [int(r.robot.joint_dofadr[j]) for j in kj]
    kept = [L.S_QFRC0 + j for j in kj]

    def cut(m, d):
        step(m, d)
        d.qfrc_applied[knees] *= 0.8

    def cut_and_book(m, d):
        cut(m, d)
        r.buf.S[kept] *= 0.8

    r.binding._installed = cut
    try:
        with pytest.raises(BindingError, match="qfrc_applied at an actuated joint dof"):
            r.run(load_gait("walk"), cfg)
        r.binding._installed = cut_and_book
        s = results.summary(r.run(load_gait("walk"), cfg))
    finally:
        r.binding._installed = step
    assert s["mechanical_closure_rel"] > 1e-3
    assert s["ledger_closure_rel"] > 1e-4


def test_rig_replays_a_robot_muscle_to_its_ledger():
    """Rig = robot: one bundle muscle's logged demand, strain and shortening speed, replayed on
    the dynamometer (the same component step and settings), give that muscle's ledger."""
    from mckibben_biped.actuators import dyno, ledger as LG
    from mckibben_biped.actuators.bundle import Bundle
    from mckibben_biped.robot import layout as L

    cfg = RunConfig(actuation="bundle", duration_s=1.5)
    res = walking.walk(cfg)
    j, side = 1, 1                                   # knee_r extensor
    a = int(res.robot.muscle_act[j, side])
    c = L.L_ACT0 + a * L.L_ACT_STRIDE
    lg = res.log
    design = res.robot.muscles[2 * j + side]
    b = Bundle(cfg.bundle().__class__(equivalent=design.fiber, n_fibers=cfg.fibers, hysteresis_band=cfg.hysteresis_band,
                                      switch_time_s=cfg.switch_time_s, min_dwell_s=cfg.min_dwell_s,
                                      demand_filter_s=cfg.demand_filter_s))
    n = len(lg)
    t = np.arange(n + 1) * res.dt
    eps = np.append(lg[:, c + L.LA_STRAIN], lg[-1, c + L.LA_STRAIN])
    v = np.append(lg[:, c + L.LA_VSHORT], 0.0)
    demand = np.append(lg[:, c + L.LA_DEMAND], 0.0)
    r = dyno.run_profile(b, eps * b.fiber.p.l0_m, demand, t, cfg.supply(), line=cfg.line(), velocity_m_s=v,
                         allow_negative_demand=True)
    robot = LG.as_dict(res.acc[a])
    assert np.allclose(r.series["pressure_Pa"], lg[:, c + L.LA_PRESSURE], rtol=1e-9, atol=1e-3)
    for k in ("supply", "meter_in_throttling", "meter_out_throttling", "fiber_loss", "delivered", "refill",
              "switching_loss", "charge", "returned", "mechanical_positive"):
        assert r.totals[k] == pytest.approx(robot[k], rel=1e-9, abs=1e-9), k


def _spied_walk(actuation, duration_s, timestep_s=None):
    """A short walk on the uncompiled step with a spy around it: at every control step the
    joints' qpos and qvel before the step (MuJoCo's, not the logged encoder side) and the
    torques the step kept for its booking (S_QFRC0); the run's end adds the final qpos.
    Returns the summary, sum_k tau_k . (q_{k+1} - q_k), the work done on the hinges along the
    path MuJoCo moved them, from positions alone, and sum_k tau_k . qvel_k dt, the work at the
    velocity the step saw, from MjData's qvel rather than the step's S_QVEL0."""
    from mckibben_biped.robot import layout as L
    from mckibben_biped.robot.model import load
    from mckibben_biped.robot.run import Runner
    r = Runner(load(), compiled=False)
    if timestep_s is not None:
        r.robot.model.opt.timestep = timestep_s
    dt = r.robot.model.opt.timestep
    step, qa, va = r.binding._installed, r.robot.joint_qadr, r.robot.joint_dofadr
    q, v, tau = {}, {}, {}

    def spy(m, d):
        k = int(r.buf.S[L.S_STEP])
        q[k], v[k] = d.qpos[qa].copy(), d.qvel[va].copy()
        step(m, d)
        tau[k] = r.buf.S[L.S_QFRC0:L.S_QFRC0 + 6].copy()

    r.binding._installed = spy
    try:
        res = r.run(load_gait("walk"), RunConfig(actuation=actuation, duration_s=duration_s, compiled=False))
    finally:
        r.binding._installed = step
    n = int(r.buf.S[L.S_STEP])
    q[n] = r.d.qpos[qa].copy()
    return (results.summary(res), sum(float(tau[k] @ (q[k + 1] - q[k])) for k in range(n)),
            sum(float(tau[k] @ v[k]) * dt for k in range(n)))


@pytest.mark.parametrize("actuation", ["bundle", "cylinder"])
def test_integrated_work_is_torque_times_joint_displacement(actuation):
    """mechanical_integrated (the step's tau_k x the qvel MuJoCo integrated, booked a step late)
    against sum tau_k (q_{k+1} - q_k) from MuJoCo's qpos, which implicitfast (mjcf/biped.xml;
    its position update is semi-implicit Euler's, qpos += qvel_{k+1} dt) moves by
    qvel_{k+1} dt: equal to rounding (1e-9 relative; ~1e-13 is the subtraction of positions).
    The coupling gap is rebuilt from the spy alone, that sum less sum tau_k qvel_k dt from
    MjData's qvel at each step's start, and must be the summary's to the same rounding (of the
    work: the gap is a few per cent of it); it must show (> 1e-3 of the work)."""
    s, w, w_applied = _spied_walk(actuation, 0.3)
    assert s["mechanical_integrated_J"] == pytest.approx(w, rel=1e-9)
    assert abs(s["coupling_gap_J"]) > 1e-3 * abs(w)
    assert s["coupling_gap_J"] == pytest.approx(w - w_applied, abs=1e-9 * abs(w))


@pytest.mark.parametrize("actuation", ["bundle", "cylinder"])
def test_coupling_gap_is_first_order_in_the_timestep(actuation):
    """The gap, sum tau_k (qvel_{k+1} - qvel_k) dt = sum tau_k qacc_k dt^2 over T / dt steps,
    is O(dt): halving MuJoCo's timestep on the same 0.3 s of walk must halve it. Measured
    (this test's runs and at 0.2 / 0.5 s, down to dt / 4): ratios 2.03-2.21, the excess over
    2 shrinking with dt. The band 1.7-2.5 passes a first-order gap and fails a constant one
    (ratio 1, a booking error that does not vanish with dt) or a second-order one (4). It is
    positive (tau_k . M^-1 tau_k dt^2 > 0 dominates): the work along MuJoCo's path exceeds the
    work the fluid side was charged for; the body's kinetic energy takes half that excess
    (tests/robot/test_coupling_midpoint.py)."""
    coarse = _spied_walk(actuation, 0.3)[0]
    fine = _spied_walk(actuation, 0.3, timestep_s=5e-4)[0]   # the model's is 1e-3 (mjcf/biped.xml)
    assert not coarse["fell"] and not fine["fell"]
    assert coarse["coupling_gap_J"] > 0.0 and fine["coupling_gap_J"] > 0.0
    assert 1.7 < coarse["coupling_gap_J"] / fine["coupling_gap_J"] < 2.5
