"""Owns MuJoCo's process-global mjcb callbacks for one model and one MjData.

Two paths through the same callbacks:
- compiled: numba cfuncs handed to mujoco.set_mjcb_* as ctypes function pointers. They
  reach MjData's arrays through addresses fixed when the binding is built (MjData
  never moves its buffers), so a step costs no Python at all;
- reference: plain Python callables calling the interpreted twin of the same step.

The callbacks are global to the process, so only one binding may be active: a second
`with` is refused with a clear error, and leaving restores what was installed before.
Install only after the model is compiled (robot/model.py compiles with none installed).
"""
from __future__ import annotations


import mujoco
import numba
from numba import types
from numba.extending import intrinsic

from mckibben_biped.robot import layout as L
from mckibben_biped.robot.step_logic import control_step

_SETTERS = ("control", "act_dyn", "act_gain", "act_bias")


class BindingError(RuntimeError):
    """A second model bound in the same process, or a binding used wrongly."""


@intrinsic
def _f64ptr(typingctx, addr):
    """int64 address -> float64* (the address is a compile-time constant of the cfunc)."""
    sig = types.CPointer(types.float64)(types.int64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))
    return sig, codegen


def _compile(d: mujoco.MjData, m: mujoco.MjModel, buf: L.Buffers):
    """Build the cfuncs around the addresses of this MjData's and these buffers' arrays."""
    nq, nv, nu, na, nb = m.nq, m.nv, m.nu, m.na, m.nbody
    a_qpos, a_qvel, a_act = d.qpos.ctypes.data, d.qvel.ctypes.data, d.act.ctypes.data
    a_alen, a_avel = d.actuator_length.ctypes.data, d.actuator_velocity.ctypes.data
    a_aforce = d.actuator_force.ctypes.data
    a_bias, a_xpos = d.qfrc_bias.ctypes.data, d.xpos.ctypes.data
    a_xquat, a_sens, ns = d.xquat.ctypes.data, d.sensordata.ctypes.data, max(m.nsensordata, 1)
    a_P, a_JP, a_MP, a_T = buf.P.ctypes.data, buf.JP.ctypes.data, buf.MP.ctypes.data, buf.T.ctypes.data
    a_S, a_ACC, a_F, a_AD = buf.S.ctypes.data, buf.ACC.ctypes.data, buf.FOUT.ctypes.data, buf.ADOT.ctypes.data
    a_LOG = buf.LOG.ctypes.data
    a_SB, a_PW, a_TAU = buf.SB.ctypes.data, buf.PW.ctypes.data, buf.TAU.ctypes.data
    sP, sJP, sMP, sT = buf.P.shape, buf.JP.shape, buf.MP.shape, buf.T.shape
    sS, sACC, sLOG = buf.S.shape, buf.ACC.shape, buf.LOG.shape
    sSB, sPW, sTAU = buf.SB.shape, buf.PW.shape, buf.TAU.shape
    carray = numba.carray

    @numba.cfunc(types.void(types.voidptr, types.voidptr))
    def c_control(m_ptr, d_ptr):
        control_step(carray(_f64ptr(a_qpos), (nq,)), carray(_f64ptr(a_qvel), (nv,)),
                     carray(_f64ptr(a_act), (na,)), carray(_f64ptr(a_alen), (nu,)),
                     carray(_f64ptr(a_avel), (nu,)), carray(_f64ptr(a_aforce), (nu,)),
                     carray(_f64ptr(a_bias), (nv,)),
                     carray(_f64ptr(a_xpos), (nb, 3)), carray(_f64ptr(a_xquat), (nb, 4)),
                     carray(_f64ptr(a_sens), (ns,)), carray(_f64ptr(a_P), sP),
                     carray(_f64ptr(a_JP), sJP), carray(_f64ptr(a_MP), sMP), carray(_f64ptr(a_SB), sSB),
                     carray(_f64ptr(a_T), sT), carray(_f64ptr(a_S), sS), carray(_f64ptr(a_PW), sPW),
                     carray(_f64ptr(a_TAU), sTAU), carray(_f64ptr(a_ACC), sACC), carray(_f64ptr(a_F), (nu,)),
                     carray(_f64ptr(a_AD), (nu,)), carray(_f64ptr(a_LOG), sLOG))

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32))
    def c_dyn(m_ptr, d_ptr, i):
        return _f64ptr(a_AD)[i]

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32))
    def c_gain(m_ptr, d_ptr, i):
        return 0.0  # force = bias: the step computed it from pressure and strain

    @numba.cfunc(types.float64(types.voidptr, types.voidptr, types.int32))
    def c_bias(m_ptr, d_ptr, i):
        return _f64ptr(a_F)[i]

    return {"control": c_control, "act_dyn": c_dyn, "act_gain": c_gain, "act_bias": c_bias}


def _python(d: mujoco.MjData, buf: L.Buffers):
    step = control_step.py_func

    def control(m, dd):
        step(dd.qpos, dd.qvel, dd.act, dd.actuator_length, dd.actuator_velocity, dd.actuator_force,
             dd.qfrc_bias, dd.xpos, dd.xquat, dd.sensordata,
             buf.P, buf.JP, buf.MP, buf.SB, buf.T, buf.S, buf.PW, buf.TAU, buf.ACC, buf.FOUT, buf.ADOT, buf.LOG)

    return {"control": control,
            "act_dyn": lambda m, dd, i: float(buf.ADOT[i]),
            "act_gain": lambda m, dd, i: 0.0,
            "act_bias": lambda m, dd, i: float(buf.FOUT[i])}


class Binding:
    """Context manager: installs the callbacks for (model, data, buffers); one at a time."""

    _active: "Binding | None" = None

    def __init__(self, m: mujoco.MjModel, d: mujoco.MjData, buf: L.Buffers, compiled: bool = True):
        self.m, self.d, self.buf, self.compiled = m, d, buf, compiled
        self._fns = _compile(d, m, buf) if compiled else _python(d, buf)
        self._saved = None

    def __enter__(self):
        if Binding._active is not None:
            raise BindingError("another model is already bound to MuJoCo's global callbacks in this "
                               "process; leave its `with Binding(...)` block first (one active model per process)")
        self._saved = {k: getattr(mujoco, f"get_mjcb_{k}")() for k in _SETTERS}
        for k in _SETTERS:
            fn = self._fns[k]
            getattr(mujoco, f"set_mjcb_{k}")(fn.ctypes if self.compiled else fn)
        Binding._active = self
        return self

    def __exit__(self, *exc):
        for k in _SETTERS:
            getattr(mujoco, f"set_mjcb_{k}")(self._saved[k])
        Binding._active = None
        return False
