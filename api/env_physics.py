"""The biped's dm_control Physics (api/env.py): `BipedPhysics`, its control callback's
residency between steps, and its named readings (SI).

The package's own MJCF stepped with MuJoCo's `mj_step` under the package's
compiled control callback (robot/binding.py), the same step, hydraulics and ledger as
`mckibben walk`. The callback (`mjcb_control`) is process-global. The physics installs
its own at its first step and leaves it installed between steps, which saves the get and
two sets of an install and restore per step (about 2-3 us of a 120-140 us step). What
makes that safe, checked every step for a few comparisons:
- what is installed is compared with ours before each step: if other code installed
  another callback meanwhile, ours is installed for that step only and theirs restored
  after (so theirs never runs in our steps, ours never in theirs), and if another
  environment's is there, ours takes its place;
- the control-step count of the buffers must have moved by exactly the physics steps:
  a control step that ran outside them (a raw `mujoco.mj_forward`/`mj_step` on this
  MjData while ours sat installed) raises BindingError at the next step, until a reset;
  a step in which ours did not run every sub-step raises at once;
- `forward()` uninstalls it first, so its forward pass runs no control step; a reset's
  forward passes (dm_control's) run with actuation disabled, in which MuJoCo calls no
  control callback, so it stays installed through a reset (building an episode's start
  the first time uninstalls it); a `walk()` in between binds its own callback and puts
  ours back;
- another MjData stepped while ours sits installed reaches it and is refused (robot/
  binding.py): it gets nothing from it, as if nothing were installed.
`env.close()` (or `physics.release()`) uninstalls it; `physics.bound()` also claims the
process's binding over a block (a `walk()` is then refused). The slot numbers of the
step's buffers stay in robot/: this module reaches them through robot/env_step.py.
"""
from __future__ import annotations

import contextlib
import copy

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper as dm_wrapper

from mckibben_biped.actuators.bundle import BS_N_ACT
from mckibben_biped.robot import env_step as ES
from mckibben_biped.robot import model as robot_model
from mckibben_biped.robot.binding import Binding, BindingError
from mckibben_biped.robot.run import CAPSULE_RADIUS_M, FALL_TORSO_Z_M, is_cylinder

_NO_ACTUATION = int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)

_RESIDENT: list = [None]   # the BipedPhysics whose control callback sits installed between its steps


class BipedPhysics(dm_mujoco.Physics):
    """dm_control Physics of the biped on the package's compiled callbacks.

    Build it with `BipedPhysics.from_robot(robot, compiled=True)`. Named accessors work as in
    any dm_control physics (`physics.named.data.qpos["knee_r"]`); the methods below read
    what this robot adds: pressures, active fibers, foot forces, the ledger.

    Its control callback stays installed between its steps (MuJoCo's `mjcb_control` is
    process-global; see the module docstring for why that is safe, and `release()`).
    """

    robot: robot_model.RobotModel = None
    _held = False       # inside bound(): the binding is claimed for the whole block
    _resident = False   # our callback was left installed after our last step
    _cb = None          # the object the binding installs, compared with what is installed per step
    _announced = 0      # physics steps the task's action write already began (ES.write_action)
    _restart = False    # the coming reset restores a saved episode start (BipedEnvironment.reset)
    _m = _d = None      # the raw MjModel and MjData (from_robot sets them)

    @classmethod
    def from_robot(cls, robot: robot_model.RobotModel, compiled: bool = True) -> "BipedPhysics":
        # A model of its own: dm_control wraps the struct it is given without copying, and this
        # physics and its users edit it (after_reset's disableflags; physics.model), while the
        # environments of a process share one RobotModel (api/env.py caches them). mj_copyModel,
        # not a second compile: the same struct, byte for byte, at about a sixth of the cost. The
        # first episode sets the boom's pitch spring on this copy (fill_buffers' model=).
        physics = cls.from_model(dm_wrapper.MjModel(copy.copy(robot.model)))
        physics.robot = robot
        # the raw MuJoCo structs: the readings below index them directly (dm_control's
        # wrapper attributes cost microseconds each, and an env step reads a dozen)
        physics._m, physics._d = m, d = physics.model.ptr, physics.data.ptr
        physics.buffers = ES.env_buffers(m, robot.nact)
        physics.binding = Binding(m, d, physics.buffers, compiled=compiled)
        # what the binding installs (and MuJoCo's get_mjcb_control then returns): the per-step
        # check compares the installed callback with it
        physics._cb = physics.binding._installed
        # MuJoCo's warning counters (dm_control raises PhysicsError when a step adds to them)
        physics._warning_counts = d.warning.number
        physics._S = physics.buffers.S
        physics._count = ES.step_counter(physics.buffers)   # control steps run (a view)
        physics._overwritten = ES.overwrite_counter(physics.buffers)   # (a view)
        physics._gate = np.zeros(2)
        physics.sync_steps()
        # index arrays, computed once: each reading is then one numpy take
        physics._qadr = robot.joint_qadr.astype(np.int64)
        physics._dadr = robot.joint_dofadr.astype(np.int64)
        physics._act_muscle = robot.muscle_act.ravel().astype(np.int64)   # rows of buffers.PSTATE
        physics._act_cyl = robot.cylinder_act.astype(np.int64)
        physics._touch = np.array(robot.touch_adr, dtype=np.int64)
        physics._legs = robot.leg_bodies[[0, 1, 3, 4]].astype(np.int64)
        physics._root = robot.root_qadr.astype(np.int64)
        physics._torso_z0 = robot.torso_rest_z_m   # the torso origin's height at rootz = 0, m
        return physics

    def sync_steps(self) -> None:
        """Take the buffers' control-step count as it stands (after a reset refilled them)."""
        self._gate[:] = self._count[0]
        self._announced = 0

    def step(self, nstep: int = 1) -> None:
        """nstep physics steps, each with the package's control step.

        Checked per step, for the price of a few comparisons: that no control step ran on
        this MjData since the last one (a raw mj_forward or mj_step while the callback sat
        installed), that the callback installed is ours (otherwise it is installed for these
        steps only, and what was there is restored), and afterwards that it ran once per
        physics step, and that nothing wrote qfrc_applied at the actuated dofs between steps
        (robot/binding.py: perturb through the root's dofs or xfrc_applied). A failed check
        raises BindingError; the steps never run silently without the hydraulics. With
        actuation disabled (mjDSBL_ACTUATION) no control step runs, and the last hand-over
        is taken back first (ES.drop_hand_over): no actuator force, as MuJoCo's actuators gave.
        """
        if self._announced == nstep:   # the task's action write did begin_step (one compiled call)
            self._announced = 0
        else:
            self._announced = 0
            stray = ES.begin_step(self._S, self._gate, nstep)   # the control-step count check
            if stray:
                self.refuse_stray(stray)
        if self._m.opt.disableflags & _NO_ACTUATION:
            # MuJoCo runs no control callback then but still adds qfrc_applied: the last
            # hand-over is taken back, so that disabled actuation means no actuator force
            ES.drop_hand_over(self.buffers, self._d, self._dadr)
            with self.check_invalid_state():
                mujoco.mj_step(self._m, self._d, nstep)
            return
        with self.check_invalid_state():
            if (self._resident or self._held) and mujoco.get_mjcb_control() is self._cb:
                mujoco.mj_step(self._m, self._d, nstep)
            else:
                self._install_and_step(nstep)
        if self._count[0] != self._gate[1]:
            ran = self._count[0] - self._gate[0]
            self._gate[1] = self._count[0]
            raise BindingError(f"the package's control step ran {ran:g} time(s) in {nstep} physics step(s): "
                               "another control callback replaced it while MuJoCo stepped")
        if self._overwritten[0]:   # qfrc_applied written at an actuated dof between steps
            self.binding.check()

    def refuse_stray(self, stray: float):
        """Raise for control steps that ran on this MjData outside its steps (ES.begin_step)."""
        raise BindingError(
            f"{stray:g} control step(s) ran on this physics' MjData outside its steps (mujoco.mj_forward "
            "or mj_step called on it directly while its callback was installed): its pressures and "
            "ledger moved outside the episode. Reset the environment; call physics.forward(), or "
            "physics.release() first, to work on its MjData by hand")

    @staticmethod
    def release_any() -> None:
        """Uninstall the control callback that any BipedPhysics of this process left installed."""
        if _RESIDENT[0] is not None:
            _RESIDENT[0].release()

    def _install_and_step(self, nstep: int) -> None:
        """The slow path: our callback is not the one installed."""
        if self._held:
            raise BindingError("inside bound(), another control callback replaced this physics' one; "
                               "the step was not run")
        if self._take_slot():
            mujoco.mj_step(self._m, self._d, nstep)
            return
        # someone else's control callback: ours for these steps only, theirs restored after
        if self._resident:
            self._drop_residency()
        with self.binding:
            mujoco.mj_step(self._m, self._d, nstep)

    def _take_slot(self) -> bool:
        """Install our callback to stay, where what is installed is nothing, ours (put back by
        a binding that saved it), or another environment's left installed (whose next step
        installs its own back). False, changing nothing, where it is other code's."""
        installed = mujoco.get_mjcb_control()
        holder = _RESIDENT[0]
        if not (installed is None or installed is self._cb or (holder is not None and installed is holder._cb)):
            return False
        if holder is not None and holder is not self:
            holder._drop_residency()
        if installed is not self._cb:
            mujoco.set_mjcb_control(self._cb)
        self._resident = True
        _RESIDENT[0] = self
        return True

    def install(self) -> bool:
        """Install the control callback now, as the next step would (it then stays installed
        between steps: `release()`); the step then finds it there. Returns False, and installs
        nothing, where other code's callback is installed (each step then installs ours for
        itself and restores theirs). Inside bound() it is installed already."""
        if self._held:
            return True
        return self._take_slot()

    def _drop_residency(self) -> None:
        """Forget that our callback sits installed (another took its place, or it is being removed).
        The refusals it counted meanwhile were other models' MjData, which it left alone
        (as if nothing were installed), so they are forgotten too."""
        self._resident = False
        if _RESIDENT[0] is self:
            _RESIDENT[0] = None
        ES.clear_refusals(self.buffers)

    def release(self) -> None:
        """Uninstall this physics' control callback if it sits installed between steps (the next
        step installs it again). Environment.close() calls it. Inside bound() it does nothing."""
        if self._held:
            return
        if mujoco.get_mjcb_control() is self._cb:
            mujoco.set_mjcb_control(None)
        if self._resident:
            self._drop_residency()

    @contextlib.contextmanager
    def bound(self):
        """Claim the process's binding for a block of steps (a rollout).

        The callback stays installed between steps by default; inside this block the binding
        is also claimed, so no other model can be bound in this process (a `walk()` is
        refused), another MjData stepped meanwhile (which the callback refuses: it gets no
        force from it) makes the binding raise BindingError when the block ends, and a reset
        is refused.
        """
        if self._resident:
            self._drop_residency()   # the block starts its own count of refusals
        try:
            with self.binding:
                self._held = True
                try:
                    yield self
                finally:
                    self._held = False
        finally:
            if mujoco.get_mjcb_control() is self._cb:   # the binding put ours back: it stays
                self._resident = True
                _RESIDENT[0] = self

    def reset(self, keyframe_id=None):
        if self._held:
            raise RuntimeError("BipedPhysics: reset inside bound(); leave it first (an episode's "
                               "start refills the buffers the block's steps charge)")
        if self._restart and keyframe_id is None:
            # the environment's reset: its task restores every integration input of MjData next
            # (WalkTask.initialize_episode) and after_reset's forward pass the rest, so dm_control's
            # mj_resetData and forward pass here would be overwritten work (~60 us in a rollout)
            self._restart = False
            return
        # dm_control's reset runs its forward passes with actuation disabled, and MuJoCo then
        # calls no control callback: ours may stay installed (forward() below). The last step's
        # integrated work is booked while MjData still holds the qvel MuJoCo integrated it with
        ES.book_integrated(self.buffers, self._d.qvel)
        super().reset(keyframe_id)
        # mj_resetData zeroed qfrc_applied: the step's kept torques go with it
        ES.forget_hand_over(self.buffers)

    def after_reset(self):
        """dm_control's after_reset: a forward pass with actuation disabled (MuJoCo then calls
        no control callback, so ours may stay installed), checked for MuJoCo's warnings. The
        flag is set directly: dm_control's `model.disable()` context costs ~4 us by itself."""
        if self._held:
            raise RuntimeError("BipedPhysics: reset inside bound(); leave it first (its forward pass "
                               "would run a control step and charge the ledger)")
        if self._m is None:   # while dm_control builds it (its _reload_from_data calls this)
            super().after_reset()
            return
        opt = self._m.opt
        flags = opt.disableflags
        opt.disableflags = flags | _NO_ACTUATION
        try:
            with self.check_invalid_state():
                mujoco.mj_forward(self._m, self._d)
        finally:
            opt.disableflags = flags

    def forward(self):
        """mj_forward without a control step (the callback is not installed while it runs)."""
        if self._m is None or self._m.opt.disableflags & _NO_ACTUATION:   # (None: while dm_control builds it)
            # MuJoCo skips mjcb_control in a forward pass with actuation disabled (dm_control's
            # reset and after_reset run theirs so): no control step runs, ours can stay installed
            super().forward()
            return
        if self._held:
            mujoco.set_mjcb_control(None)
            try:
                super().forward()
            finally:
                mujoco.set_mjcb_control(self._cb)
            return
        self.release()
        super().forward()

    def free(self):
        self.release()
        super().free()

    # -- named readings (SI) ---------------------------------------------------------------
    def joint_angles(self) -> np.ndarray:
        """Joint angles, rad, JOINTS order (hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l)."""
        return self._d.qpos[self._qadr]

    def joint_velocities(self) -> np.ndarray:
        """Joint angular velocities, rad/s, JOINTS order."""
        return self._d.qvel[self._dadr]

    def pressures(self, actuation: str) -> np.ndarray:
        """Muscle manifold pressures (12, Pa, joint then flexor/extensor), or cylinder pressure
        differences (6, Pa): the pressure states the control step integrates."""
        return self.buffers.PSTATE[self._act_cyl if is_cylinder(actuation) else self._act_muscle]

    def active_fibers(self) -> np.ndarray:
        """Fibers recruited per muscle (12), joint then flexor/extensor."""
        return self.buffers.SB[:, BS_N_ACT].copy()

    def foot_forces(self) -> np.ndarray:
        """Normal ground force on the right and left foot, N (the touch sensors)."""
        return self._d.sensordata[self._touch]

    def torso_velocity(self) -> np.ndarray:
        """Torso velocity, m/s: forward (x) and up (z)."""
        return self._d.qvel[self._root[:2]]

    def torso_height(self) -> float:
        """Height of the torso origin (hip level) above the floor, m."""
        return float(self._d.qpos[self._root[1]] + self._torso_z0)

    def supply_energy(self) -> float:
        """Hydraulic supply energy drawn since the episode began, J (the ledger's total)."""
        return ES.supply_energy(self.buffers)

    def ledger(self) -> dict:
        """The ledger since the episode began, J, over all actuators (actuators/ledger.TERMS)."""
        return ES.ledger(self.buffers, self._d.qvel)

    def fallen(self) -> bool:
        """robot/run.py's fall rule: torso below 0.55 m, or a hip or knee touching the floor."""
        if self.torso_height() < FALL_TORSO_Z_M:
            return True
        return bool(self._d.xpos[self._legs, 2].min() < CAPSULE_RADIUS_M)
