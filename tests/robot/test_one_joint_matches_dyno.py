"""One bundle, two hosts: a one-joint MuJoCo model and the dynamometer, on the same stroke.

The robot's step calls the bundle's component step (actuators/bundle.step_bundle) with the
strain and shortening speed MuJoCo gives, lets MuJoCo integrate the manifold pressure as the
actuator's `act`, and books the powers with actuators/ledger.book (robot/step_logic.actuator_step).
Here the same component calls run inside MuJoCo's control callback on a one-joint model built
with MjSpec: a slide whose coordinate is the muscle's contraction, pulled back by a preloaded
spring, so the stroke comes out of MuJoCo's dynamics. The recorded stroke, speed and demand are
then replayed on the rig (actuators/dyno.run_profile). Both ledgers must agree: the inputs are
the same numbers and both integrate the pressure with the same explicit Euler step, so what is
left is floating-point rounding (the rig's dt is a difference of sample times). Tolerance 1e-9
relative, far below any physical effect and far above rounding (~1e-13 seen).
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mckibben_biped.actuators import dyno, ledger as LG, presets
from mckibben_biped.actuators.bundle import BS_N_ACT, Bundle, new_state, step_bundle
from mckibben_biped.actuators.ledger import closure_rel
from mckibben_biped.actuators.valve import LineParams, ValveParams

DT = 1e-3
STEPS = 3000
PRELOAD_N = 300.0
STIFFNESS_N_M = 12_000.0
MASS_KG = 2.0


def _one_joint_model() -> mujoco.MjModel:
    """A slide (q = contraction, m) with a mass, a spring that opposes contraction, an
    integrator actuator whose act is the manifold pressure (ctrl = dp/dt) and a motor that
    applies the bundle's tension."""
    spec = mujoco.MjSpec()
    spec.option.timestep = DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.gravity = [0.0, 0.0, 0.0]
    body = spec.worldbody.add_body(name="load", pos=[0, 0, 0])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0], mass=MASS_KG,
                  contype=0, conaffinity=0)
    j = body.add_joint(name="stroke", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    j.damping = [20.0, 0.0, 0.0]
    j.stiffness = [STIFFNESS_N_M, 0.0, 0.0]
    j.springref = -PRELOAD_N / STIFFNESS_N_M   # spring force on q: -(preload + k q)
    pressure = spec.add_actuator(name="pressure", target="stroke", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    pressure.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
    pressure.gainprm[0] = 0.0           # carries the state only; applies no force
    pressure.biasprm[:3] = [0.0, 0.0, 0.0]
    pressure.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    pressure.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE
    tension = spec.add_actuator(name="tension", target="stroke", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    tension.gainprm[0] = 1.0            # force = ctrl: the bundle's tension, + contracts
    tension.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec.compile()


def _spring_N(q: float) -> float:
    return PRELOAD_N + STIFFNESS_N_M * q


def test_bundle_in_a_one_joint_mujoco_model_books_the_rigs_ledger():
    supply, valve, line = presets.SUPPLY, ValveParams(), LineParams()
    bundle = Bundle(presets.bundle_params(4))
    l0 = bundle.fiber.p.l0_m
    prm = bundle.row(supply, valve, line)
    st, pw, acc = new_state(), np.zeros(LG.W_SIZE), np.zeros(LG.ACC_COLS)
    m = _one_joint_model()
    d = mujoco.MjData(m)
    d.act[0] = supply.tank_Pa           # the rig also starts at the return pressure
    rec = {"x": [], "v": [], "F": [], "p": [], "n": []}

    def control(m_, d_):
        # the demand: hold the spring, and ask for more on a slow wave so fibers come and go
        t = d_.time
        q, v = float(d_.qpos[0]), float(d_.qvel[0])
        demand = _spring_N(q) * (1.0 + 0.6 * np.sin(2 * np.pi * 0.8 * t))
        p = float(d_.act[0])
        ten, pdot = step_bundle(prm, st, pw, demand, q / l0, v, p, t, DT, supply.supply_Pa,
                                line.compliance_m3_Pa)
        LG.book(acc, pw, DT)
        d_.ctrl[0] = pdot
        d_.ctrl[1] = ten
        rec["x"].append(q)
        rec["v"].append(v)
        rec["F"].append(demand)
        rec["p"].append(p)
        rec["n"].append(st[BS_N_ACT])

    saved = mujoco.get_mjcb_control()
    mech = 0.0
    try:
        mujoco.set_mjcb_control(control)
        for _ in range(STEPS):
            mujoco.mj_step(m, d)
            # MuJoCo's own applied force times the velocity it was applied at (robot/step_logic.mujoco_work)
            mech += float(d.actuator_force[1] * d.actuator_velocity[1]) * DT
    finally:
        mujoco.set_mjcb_control(saved)

    x = np.array(rec["x"] + [float(d.qpos[0])])
    v = np.array(rec["v"] + [float(d.qvel[0])])
    F = np.array(rec["F"] + [rec["F"][-1]])
    t = np.arange(STEPS + 1) * DT
    assert x.max() - x.min() > 0.01, "the stroke must move for the test to say anything"
    assert len(set(rec["n"])) >= 2, "fibers must be recruited and released"
    rig = dyno.run_profile(bundle, x, F, t, supply, valve=valve, line=line, velocity_m_s=v,
                           allow_negative_demand=True)

    mj = LG.as_dict(acc)
    mj["mechanical_applied"] = mech
    for k in ("supply", "throttling", "delivered", "mechanical_positive", "mechanical_negative",
              "returned", "mechanical_applied"):
        assert mj[k] == pytest.approx(rig.totals[k], rel=1e-9, abs=1e-9), k
    assert np.allclose(rig.series["pressure_Pa"], rec["p"], rtol=1e-9, atol=1e-3)
    # and each ledger closes on its own (an independent check, not a comparison)
    assert closure_rel(rig.totals) < 1e-6
    assert closure_rel(mj) < 1e-6
