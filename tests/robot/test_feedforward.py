"""Pinocchio's RNEA (the feedforward's engine) against MuJoCo's own inverse dynamics."""
import mujoco
import numpy as np
import pinocchio as pin

from mckibben_biped.robot.model import default_model_path


def test_pin_rnea_matches_mj_inverse():
    path = str(default_model_path())
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    pm = pin.buildModelFromMJCF(path)
    pd = pm.createData()
    # pin reads the armature; MuJoCo's inverse adds the joint damping, which RNEA does not model.
    assert np.allclose(pm.armature, m.dof_armature)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT   # no contacts, no limits
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v, a = rng.normal(size=m.nq) * 0.3, rng.normal(size=m.nv), rng.normal(size=m.nv)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
        mujoco.mj_inverse(m, d)
        tau = pin.rnea(pm, pd, q, v, a) + m.dof_damping * v
        assert np.max(np.abs(d.qfrc_inverse - tau)) < 1e-10
