"""What the coupling gap is, on one hinge where it can be computed by hand.

MuJoCo's velocity update under Euler / implicitfast (no damping to make them differ) is
M (v1 - v0) = tau dt, so the body's kinetic energy changes by
1/2 M (v1^2 - v0^2) = tau (v0 + v1) / 2 dt: the midpoint of the work at the fluid side's
velocity (tau v0 dt, mechanical_applied) and at the velocity MuJoCo moved the joint by
(tau v1 dt, mechanical_integrated, = tau delta q). The energy the explicit coupling makes
for the body is therefore half the coupling gap; tau delta q exceeds the kinetic energy
by the other half, the position update's own error.

The work is booked by the step's own functions (robot/step_logic.mujoco_work, called
uncompiled on the buffers' arrays) in the order control_step calls them, the last step as
robot/run.py books it, so that a change in the booking shows here.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mckibben_biped.actuators import ledger as LG
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.step_logic import applied_work, integrated_work, mujoco_work

_XML = """
<mujoco>
  <option timestep="{dt}" integrator="{integrator}" gravity="0 0 0">
    <flag contact="disable" energy="enable"/>
  </option>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="0 1 0" armature="0.01"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1.5"/>
    </body>
  </worldbody>
</mujoco>
"""


def _run(torque, n, dt=1e-3, integrator="implicitfast", v0=0.0):
    """n MuJoCo steps of one hinge with qfrc_applied = torque(k); returns the booked applied
    and integrated work (J), the kinetic energy's change from MuJoCo's energyVel and
    sum tau_k (q_{k+1} - q_k) from its qpos."""
    m = mujoco.MjModel.from_xml_string(_XML.format(dt=dt, integrator=integrator))
    d = mujoco.MjData(m)
    d.qvel[0] = v0
    mujoco.mj_forward(m, d)
    ke0 = float(d.energy[1])
    # the step's buffers for one joint: every joint row points at the hinge's dof and books on
    # actuator row 0; only joint 0 carries a torque, so the other rows add exact zeros
    P = np.zeros(L.P_SIZE)
    P[L.DT], P[L.SCHEME] = dt, L.SCHEME_CYLINDER
    JP = np.zeros((6, L.JP_COLS))
    JP[:, L.J_DOFADR], JP[:, L.J_ACT_CYL] = float(m.jnt_dofadr[0]), 0.0
    # (mujoco_work's check that qfrc_applied still holds each row's torque counts every step in
    # S_OVERWRITTEN, rows 1-5 sharing joint 0's dof: the count is not used here)
    S = np.zeros(max(L.S_QFRC0 + 6, L.S_OVERWRITTEN + 1))
    ACC = np.zeros((1, LG.ACC_COLS))
    tau_dq = 0.0
    for k in range(n):
        mujoco_work.py_func(d.qfrc_applied, d.qvel, P, JP, S, ACC)   # books step k-1, keeps qvel_k
        tau = torque(k)
        d.qfrc_applied[0] = tau                                      # as hand_over writes it
        S[L.S_QFRC0] = tau
        S[L.S_STEP] = k + 1.0
        q = float(d.qpos[0])
        mujoco.mj_step(m, d)
        tau_dq += tau * (float(d.qpos[0]) - q)
    applied_work.py_func(P, JP, S, ACC)                               # the last step, as run.py books it
    integrated_work.py_func(d.qvel, P, JP, S, ACC)
    applied = float(ACC[0, LG.A_MECH_MJ])
    mujoco.mj_forward(m, d)
    return applied, float(ACC[0, LG.A_MECH_INT]), float(d.energy[1]) - ke0, tau_dq


@pytest.mark.parametrize("integrator", ["implicitfast", "Euler"])
@pytest.mark.parametrize("torque, v0", [(lambda k: 2.0, 0.0),
                                        (lambda k: 2.0 * math.sin(0.013 * k) + 0.5 * math.cos(0.05 * k), 1.3)],
                         ids=["constant", "varying"])
def test_kinetic_energy_takes_the_midpoint_of_applied_and_integrated_work(torque, v0, integrator):
    """Delta KE = (applied + integrated) / 2 to rounding (1e-12 relative), and it is neither
    alone: each misses it by half the gap (~1e-3 relative here, 1000 steps of 1 ms). The
    integrated work is tau . delta q along MuJoCo's path (its position update moves the hinge
    by qvel_{k+1} dt). Measured on this hinge, constant 2 N m from rest, both integrators:
    Delta KE 34.127380 J, the midpoint within 6e-13 J; tau . delta q = integrated 34.161508;
    applied 34.093253 (each 0.034127 J, half the gap, away)."""
    applied, integrated, dke, tau_dq = _run(torque, 1000, integrator=integrator, v0=v0)
    mid = 0.5 * (applied + integrated)
    assert dke == pytest.approx(mid, rel=1e-12)
    assert integrated == pytest.approx(tau_dq, rel=1e-12)
    half_gap = 0.5 * abs(integrated - applied)
    assert half_gap > 1e-4 * abs(dke)
    # each single work misses Delta KE by half the gap, far beyond the rounding the midpoint meets
    assert abs(dke - applied) == pytest.approx(half_gap, rel=1e-6)
    assert abs(integrated - dke) == pytest.approx(half_gap, rel=1e-6)


def test_the_midpoint_excess_is_first_order_in_the_timestep():
    """The energy the coupling makes, integrated - Delta KE (= gap / 2), over the same 1 s of
    constant torque: halving dt halves it (a first-order error, tau^2/M dt / 2 per unit time)."""
    coarse = _run(lambda k: 2.0, 1000, dt=1e-3)
    fine = _run(lambda k: 2.0, 2000, dt=5e-4)
    excess = [r[1] - r[2] for r in (coarse, fine)]
    assert excess[0] > 0.0 and excess[1] > 0.0
    assert excess[0] / excess[1] == pytest.approx(2.0, rel=1e-3)
