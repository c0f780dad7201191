"""Owns MuJoCo's process-global control callback for one model and one MjData.

One callback per step: `mjcb_control` runs the whole control step (robot/step_logic.py),
which computes every actuator's force and hands the sum per joint to MuJoCo in MjData's
qfrc_applied. The run model has no MuJoCo actuators (robot/model.py): 18 pass-through force
actuators (force = ctrl) would cost mj_step about 0.9 us of its ~9.6 for their transmission,
moment matrix and qfrc_actuator, forces the step has already computed. The
pressure states live in the binding's buffers (layout.Buffers.PSTATE) and are integrated
inside the step.

qfrc_applied at the six actuated joint dofs belongs to the bound MjData's control step: each
step overwrites it, keeps what it handed over and books that as the work MuJoCo applied.
A write there between steps would be lost unseen: the next step's hand-over overwrites it
before MuJoCo applies it (mjcb_control runs before the acceleration stage). So that step finds
it (qfrc_applied no longer the kept torques), counts the step, and `check()` raises
BindingError (the run loop checks after every chunk). Perturb the robot through the other
dofs' qfrc_applied (the root's: never touched) or through xfrc_applied. After a binding
leaves, qfrc_applied still holds the last step's forces (MuJoCo would apply them again to a
step taken outside the binding: reset them, or mj_resetData, before stepping the MjData
some other way).

Two paths through the same step:
- compiled: a numba cfunc handed to mujoco.set_mjcb_control as a ctypes function pointer.
  It reaches MjData's arrays through addresses fixed when the binding is built (MjData
  never moves its buffers), so a step costs no Python at all;
- reference: a plain Python callable calling the interpreted twin of the same step.

The cfunc's arrays are the bound MjData's, whatever MjData MuJoCo passes, so it compares
the MjData pointer it is called with against the bound one's address and refuses any
other: it does nothing (that MjData gets no actuator force: its qfrc_applied is left as it
is, whatever it holds) and counts the refusal in the buffers; the binding raises
BindingError on `check()` and when its `with` block ends, and the run loop checks after
every chunk.

The callbacks are global to the process, so only one binding may be active: a second
`with` is refused with a clear error, and leaving restores what was installed before.
Install only after the model is compiled (robot/model.py compiles with none installed).

MuJoCo's profiling timer is off while a binding is active: MjData.timer's durations read
zero for the steps of a run (their counts still count). MuJoCo's Python bindings install
a timer function of their own (`mjcb_time`, a clock reading) that mj_step calls 20-30
times a step to fill MjData.timer, about 0.7 us of a 7.6 us step, and nothing else reads
it. `mujoco.set_mjcb_time(None)` puts that default back rather than removing it, so the
binding sets the C global itself (through ctypes, `timer_slot()`) to null on entering and
back to exactly what it held on leaving, whatever that was (the default, a user's timer,
or none), as it does with the control callback. Work that wants MuJoCo's timings runs
outside a binding; `timer_off()` gives any other stepping, such as the bench's native
reference, the same timer state for a like-for-like comparison. Where MuJoCo's library cannot
be found beside the mujoco module (checked on Linux; macOS and Windows names are tried) the
timer is left as it is. A timer set with `mujoco.set_mjcb_time` while bound is replaced by
what was there before when the binding leaves.
"""
from __future__ import annotations

import contextlib
import ctypes
import glob
import os

import mujoco
import numba
from numba import types
from numba.extending import intrinsic

from mckibben_biped.robot import layout as L
from mckibben_biped.robot.step_logic import control_step


class BindingError(RuntimeError):
    """A second model bound in the same process, or a binding used wrongly."""


_TIMER = []   # [the mjcb_time slot, or None where it cannot be found], resolved once


def timer_slot() -> "ctypes.c_void_p | None":
    """MuJoCo's C global `mjcb_time` (the timer function mj_step calls) as a ctypes pointer
    into the libmujoco this process's mujoco module loaded, found once; None where the
    library or the symbol cannot be found (the timer is then left as it is)."""
    if not _TIMER:
        slot = None
        here = os.path.dirname(mujoco.__file__)
        libs = sorted(p for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")
                      for p in glob.glob(os.path.join(here, pattern)))
        try:
            # dlopen of the file already loaded returns that library: the same global
            slot = ctypes.c_void_p.in_dll(ctypes.CDLL(libs[0]), "mjcb_time") if libs else None
        except (OSError, ValueError):
            slot = None
        _TIMER.append(slot)
    return _TIMER[0]


@contextlib.contextmanager
def timer_off():
    """MuJoCo's profiling timer off inside the block (as inside a binding), then exactly what it was."""
    slot = timer_slot()
    if slot is None:
        yield
        return
    was = slot.value
    slot.value = None
    try:
        yield
    finally:
        slot.value = was


def _pointer_from_address(elem):
    """An intrinsic: int64 address -> elem* (a compile-time constant of the cfunc, or the
    log's address, read per step)."""
    @intrinsic
    def cast(typingctx, addr):
        sig = types.CPointer(elem)(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(types.CPointer(elem)))
        return sig, codegen
    return cast


_f64ptr = _pointer_from_address(types.float64)
_i64ptr = _pointer_from_address(types.int64)


@intrinsic
def _address(typingctx, ptr):
    """void* -> int64: the address MuJoCo passed, to compare with the bound MjData's."""
    sig = types.int64(types.voidptr)

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], context.get_value_type(types.int64))
    return sig, codegen


def _compile(d: mujoco.MjData, m: mujoco.MjModel, buf: L.Buffers):
    """Build the cfunc around the addresses of this MjData's and these buffers' arrays."""
    nq, nv, nact, nb, nt = m.nq, m.nv, buf.FORCE.shape[0], m.nbody, max(m.ntendon, 1)
    d_addr = int(d._address)
    a_qpos, a_qvel, a_qfrc = d.qpos.ctypes.data, d.qvel.ctypes.data, d.qfrc_applied.ctypes.data
    a_tlen, a_tvel = d.ten_length.ctypes.data, d.ten_velocity.ctypes.data
    a_AP, sAP = buf.AP.ctypes.data, buf.AP.shape
    a_AL, a_AV, a_F = buf.ALEN.ctypes.data, buf.AVEL.ctypes.data, buf.FORCE.ctypes.data
    a_bias, a_xpos = d.qfrc_bias.ctypes.data, d.xpos.ctypes.data
    a_xquat, a_sens, ns = d.xquat.ctypes.data, d.sensordata.ctypes.data, max(m.nsensordata, 1)
    a_P, a_JP, a_MP, a_T = buf.P.ctypes.data, buf.JP.ctypes.data, buf.MP.ctypes.data, buf.T.ctypes.data
    a_S, a_ACC, a_X, a_AD = buf.S.ctypes.data, buf.ACC.ctypes.data, buf.PSTATE.ctypes.data, buf.ADOT.ctypes.data
    # the log: whatever array buf.LOG_AT points to now (buf.log_into), read on every step
    a_LOG_AT, log_cols = buf.LOG_AT.ctypes.data, buf.LOG.shape[1]
    a_SB, a_PW, a_TAU = buf.SB.ctypes.data, buf.PW.ctypes.data, buf.TAU.ctypes.data
    sP, sJP, sMP, sT = buf.P.shape, buf.JP.shape, buf.MP.shape, buf.T.shape
    sS, sACC = buf.S.shape, buf.ACC.shape
    sSB, sPW, sTAU = buf.SB.shape, buf.PW.shape, buf.TAU.shape
    refused = L.S_REFUSED
    carray = numba.carray

    @numba.cfunc(types.void(types.voidptr, types.voidptr))
    def c_control(m_ptr, d_ptr):
        if _address(d_ptr) != d_addr:
            _f64ptr(a_S)[refused] += 1.0   # not the bound MjData: refuse, visibly
            return
        log_at = _i64ptr(a_LOG_AT)
        control_step(carray(_f64ptr(a_qpos), (nq,)), carray(_f64ptr(a_qvel), (nv,)),
                     carray(_f64ptr(a_tlen), (nt,)), carray(_f64ptr(a_tvel), (nt,)),
                     carray(_f64ptr(a_bias), (nv,)),
                     carray(_f64ptr(a_xpos), (nb, 3)), carray(_f64ptr(a_xquat), (nb, 4)),
                     carray(_f64ptr(a_sens), (ns,)), carray(_f64ptr(a_qfrc), (nv,)), carray(_f64ptr(a_P), sP),
                     carray(_f64ptr(a_JP), sJP), carray(_f64ptr(a_MP), sMP), carray(_f64ptr(a_SB), sSB),
                     carray(_f64ptr(a_T), sT), carray(_f64ptr(a_S), sS), carray(_f64ptr(a_PW), sPW),
                     carray(_f64ptr(a_TAU), sTAU), carray(_f64ptr(a_ACC), sACC), carray(_f64ptr(a_X), (nact,)),
                     carray(_f64ptr(a_AD), (nact,)), carray(_f64ptr(a_AP), sAP), carray(_f64ptr(a_AL), (nact,)),
                     carray(_f64ptr(a_AV), (nact,)), carray(_f64ptr(a_F), (nact,)),
                     carray(_f64ptr(log_at[0]), (log_at[1], log_cols)))

    return {"control": c_control}


def _python(d: mujoco.MjData, buf: L.Buffers):
    step = control_step.py_func
    d_addr = int(d._address)

    def control(m, dd):
        if int(dd._address) != d_addr:
            buf.S[L.S_REFUSED] += 1.0
            return
        step(dd.qpos, dd.qvel, dd.ten_length, dd.ten_velocity, dd.qfrc_bias, dd.xpos, dd.xquat, dd.sensordata,
             dd.qfrc_applied, buf.P, buf.JP, buf.MP, buf.SB, buf.T, buf.S, buf.PW, buf.TAU, buf.ACC, buf.PSTATE,
             buf.ADOT, buf.AP, buf.ALEN, buf.AVEL, buf.FORCE, buf.log)

    return {"control": control}


class Binding:
    """Context manager: installs the control callback for (model, data, buffers); one at a time."""

    _active: "Binding | None" = None

    def __init__(self, m: mujoco.MjModel, d: mujoco.MjData, buf: L.Buffers, compiled: bool = True):
        self.m, self.d, self.buf, self.compiled = m, d, buf, compiled
        self._fns = _compile(d, m, buf) if compiled else _python(d, buf)
        fn = self._fns["control"]
        self._installed = fn.ctypes if compiled else fn   # what set_mjcb_control takes
        self._saved = None
        self._timer = timer_slot()   # MuJoCo's mjcb_time, off while bound (module docstring)
        self._saved_timer = None

    def refused(self) -> int:
        """Control steps refused so far: MuJoCo called the callback with another MjData."""
        return int(self.buf.S[L.S_REFUSED])

    def overwritten(self) -> int:
        """Control steps that found qfrc_applied at a joint dof changed since the last hand-over."""
        return int(self.buf.S[L.S_OVERWRITTEN])

    def check(self):
        """Raise if any step of another MjData reached this binding's callback, or if something
        wrote qfrc_applied at the actuated joint dofs between steps."""
        n = self.refused()
        if n:
            self.buf.S[L.S_REFUSED] = 0.0
            raise BindingError(f"MuJoCo stepped an MjData this binding is not bound to ({n} control "
                               "step(s) refused: that MjData got no actuator forces); step the bound "
                               "MjData, or bind the other one in its own `with Binding(...)` block")
        n = self.overwritten()
        if n:
            self.buf.S[L.S_OVERWRITTEN] = 0.0
            raise BindingError(f"qfrc_applied at an actuated joint dof was written between control steps "
                               f"({n} step(s) found it changed): the control step owns those entries and "
                               "overwrote the write before MuJoCo applied it, so the push was lost; "
                               "perturb through the root's dofs or xfrc_applied")

    def __enter__(self):
        if Binding._active is not None:
            raise BindingError("another model is already bound to MuJoCo's global callbacks in this "
                               "process; leave its `with Binding(...)` block first (one active model per process)")
        # one get and one set each, no more: an environment enters and leaves once per step
        self._saved = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self._installed)
        if self._timer is not None:
            self._saved_timer = self._timer.value
            self._timer.value = None
        Binding._active = self
        return self

    def __exit__(self, exc_type, *exc):
        try:
            mujoco.set_mjcb_control(self._saved)
        finally:   # the timer and the active slot are given back even if that raises
            if self._timer is not None:
                self._timer.value = self._saved_timer
            Binding._active = None
        if exc_type is None and (self.buf.S[L.S_REFUSED] or self.buf.S[L.S_OVERWRITTEN]):
            self.check()
        return False
