"""The dm_control environment's view of the robot's step buffers (api/env.py calls these).

An environment step writes an action into the step's inputs and reads the observations,
reward and fall back; both need slot numbers of robot/layout.py, which stay on this side:
the environment passes named arguments and never indexes a buffer by slot itself.

Per environment step the hot path is two compiled calls: `write_action` (with the arguments
`action_args` gathers once; it does the physics' own step-count check, `begin_step`, first) and
`read_out`. The environment's steps write no log row (`log_off`): the log is an observer of
the step, and an environment reads its observations, reward and ledger from the state.
"""
from __future__ import annotations

import math
import weakref
from typing import NamedTuple

import numpy as np

from mckibben_biped.actuators import ledger as LG
from mckibben_biped.actuators.bundle import BP_N, BP_P_TANK, BS_N_ACT
from mckibben_biped.actuators.kernels import jit
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.run import pending_mujoco_work
from mckibben_biped.robot.step_logic import applied_work, integrated_work

# The action modes of write_action
MODE_TORQUE, MODE_MUSCLE = 0, 1


def env_buffers(m, nact: int) -> L.Buffers:
    """The step's buffers for one environment physics (its run model m, the robot's nact
    actuators: robot/model.RobotModel.nact), with one log row (which an environment
    leaves unwritten: `log_off`).

    Every array is a view into one contiguous block (`_BLOCK`), so that an episode's start
    is saved and restored by one copy (`episode_start`, `restore_episode_start`) instead of
    one per array: a reset after a rollout finds them out of cache, and a dozen separate
    copies there cost about 45 us against the native environment's whole keyframe reset's 7.
    The arrays' shapes, contents and C order are those L.Buffers allocates."""
    buf = L.Buffers(nact, m.nbody, log_cap=1)
    # The state arrays only: `log` is an alias of LOG and LOG_AT holds LOG's address (int64),
    # both re-pointed at LOG's view below, never copied into the float block.
    arrays = [(name, v) for name, v in vars(buf).items()
              if isinstance(v, np.ndarray) and name not in ("log", "LOG_AT")]
    block = np.empty(sum(v.size for _, v in arrays))
    c = 0
    for name, v in arrays:
        view = block[c:c + v.size].reshape(v.shape)
        view[...] = v
        setattr(buf, name, view)
        c += v.size
    _BLOCKS[buf] = block
    buf.log_into(None)   # the compiled step logs where LOG_AT points: at LOG's view in the block
    return buf


_BLOCKS = weakref.WeakKeyDictionary()   # buffers of env_buffers() -> the block their arrays view


def _block(buf: L.Buffers) -> np.ndarray:
    block = _BLOCKS.get(buf)
    if block is None:
        raise ValueError("these buffers were not made by env_buffers()")
    return block


def episode_start(buf: L.Buffers) -> np.ndarray:
    """A copy of every array of the buffers (of env_buffers()), as an episode starts from them."""
    return _block(buf).copy()


def restore_episode_start(buf: L.Buffers, start: np.ndarray) -> None:
    """Put every array of the buffers back to `start` (episode_start's copy), in one copy."""
    np.copyto(_block(buf), start)


def step_counter(buf: L.Buffers) -> np.ndarray:
    """A one-element view of the control steps these buffers have run (each call of the
    control step adds one, whatever called it)."""
    return buf.S[L.S_STEP:L.S_STEP + 1]


def overwrite_counter(buf: L.Buffers) -> np.ndarray:
    """A one-element view of the control steps that found qfrc_applied at an actuated dof
    changed since the last hand-over (robot/binding.py raises on it in check())."""
    return buf.S[L.S_OVERWRITTEN:L.S_OVERWRITTEN + 1]


def clear_refusals(buf: L.Buffers) -> None:
    """Forget the steps the callback refused (robot/binding.py counts them): MjData of other
    models stepped while this callback sat installed, which it left alone."""
    buf.S[L.S_REFUSED] = 0.0


def book_integrated(buf: L.Buffers, qvel) -> None:
    """Book the last step's mechanical_integrated (step_logic.integrated_work, as the next
    control step would have): its torques times qvel, the velocity MuJoCo integrated them with,
    which must still be in MjData (before a reset zeroes it). Once the kept torques are
    forgotten (forget_hand_over) there is nothing left to book, so booking twice adds nothing."""
    integrated_work(qvel, buf.P, buf.JP, buf.S, buf.ACC)


def forget_hand_over(buf: L.Buffers) -> None:
    """After MjData was reset (mj_resetData zeroes qfrc_applied): the last step's work is booked
    (applied_work, as the next control step would have; its integrated work needs the qvel
    the reset zeroed, so book_integrated goes before the reset) and its kept torques are
    forgotten, so that the next control step does not take the reset's zeros for a write
    between steps."""
    applied_work(buf.P, buf.JP, buf.S, buf.ACC)
    buf.S[L.S_QFRC0:L.S_QFRC0 + 6] = 0.0


def drop_hand_over(buf: L.Buffers, d, dofadr) -> None:
    """Before physics steps with actuation disabled (mjDSBL_ACTUATION), which run no control
    step: MuJoCo would still add qfrc_applied, so the last hand-over would go on acting. The
    kept torques are taken out of qfrc_applied at the joint dofs (dofadr, in JOINTS order) and
    forgotten, their step's work booked (forget_hand_over): no actuator force, as with MuJoCo's
    own actuators, while whatever else is there stays (a push written at a joint dof goes on
    acting, and the first actuated step reports it as a write between steps)."""
    d.qfrc_applied[dofadr] -= buf.S[L.S_QFRC0:L.S_QFRC0 + 6]
    book_integrated(buf, d.qvel)
    forget_hand_over(buf)


@jit
def begin_step(S, gate, sub_steps):
    """Before `sub_steps` physics steps: the control-step count is checked.
    gate: [count before the announced steps, count expected after them], set here. The count
    must be one of the two (all the announced steps ran, or none did: announced again).
    Otherwise control steps ran outside the announced ones: returns how many more than
    expected (not 0), and changes nothing (so every later call says so too, until the caller
    resets `gate` at an episode's start). Returns 0.0 when all is well."""
    now = S[L.S_STEP]
    if now != gate[1] and now != gate[0]:
        return now - gate[1]
    gate[0] = now
    gate[1] = now + sub_steps
    return 0.0


def log_off(buf: L.Buffers) -> None:
    """No log row from the filled buffers' steps (a log of no rows: S_LOG_CAP = 0). The log only
    observes the step (nothing the step computes reads it back), so the physics, the ledger
    and the observations are the same with it off; the step then skips writing the ~370
    columns of a row (the joints, every actuator's powers, every body's pose)."""
    buf.S[L.S_LOG_CAP] = 0.0


def logs(buf: L.Buffers) -> bool:
    """Whether the buffers' steps write log rows."""
    return buf.S[L.S_LOG_CAP] > 0.0


# -- set-up at reset -------------------------------------------------------------------
def feedforward(buf: L.Buffers) -> np.ndarray:
    """A copy of the gait table's feedforward torques, N m: (table rows, 6 joints)."""
    return buf.T[:, L.T_FF:L.T_FF + 6].copy()


def set_feedforward(buf: L.Buffers, tau_Nm: np.ndarray) -> None:
    """Overwrite the gait table's feedforward torques, N m: (table rows, 6 joints)."""
    buf.T[:, L.T_FF:L.T_FF + 6] = tau_Nm


def disable_controller(buf: L.Buffers) -> None:
    """No playback PD and no torso balance: the action is the whole controller."""
    buf.JP[:, L.J_KP] = 0.0
    buf.JP[:, L.J_KD] = 0.0
    buf.P[L.BAL_ON] = 0.0


def set_muscle_commands(buf: L.Buffers, on: bool, pressure_Pa: np.ndarray | None = None,
                        fibers: np.ndarray | None = None) -> None:
    """on: every bundle takes its valve commands (per muscle, Pa and fibers) from the action
    instead of the controller through allocation; off: the controller drives them."""
    buf.P[L.MUSCLE_CMD] = 1.0 if on else 0.0
    if pressure_Pa is not None:
        buf.MP[:, L.M_CMD_P] = pressure_Pa
    if fibers is not None:
        buf.MP[:, L.M_CMD_N] = fibers


def muscle_limits(buf: L.Buffers):
    """(supply Pa, tank Pa, fibers per bundle) the filled buffers hold; None before they are filled."""
    if buf.P[L.P_SUPPLY] == 0.0:
        return None
    return float(buf.P[L.P_SUPPLY]), float(buf.MP[0, BP_P_TANK]), float(buf.MP[0, BP_N])


def gait_rate(buf: L.Buffers) -> float:
    """Gait cycles per second of the filled table, 1/s."""
    return float(buf.P[L.RATE])


class ActionArgs(NamedTuple):
    """What write_action takes after the action, gathered once (action_args): the arrays'
    addresses never change."""
    mode: int               # MODE_TORQUE or MODE_MUSCLE
    bounds: np.ndarray      # (2, action size): the action's lower and upper bounds
    base: np.ndarray        # (table rows, 6): the feedforward the torques add to (MODE_TORQUE)
    target: np.ndarray      # what the action goes into: the gait table T, or the muscles' MP rows
    P: np.ndarray
    S: np.ndarray
    gate: np.ndarray        # the physics' step-count gate (begin_step)
    sub_steps: int          # physics steps per environment step; 0: unknown (the physics' step
    #                         then calls begin_step itself)


def action_args(buf: L.Buffers, mode: int, lo: np.ndarray, hi: np.ndarray, base: np.ndarray, sub_steps: int,
                gate: np.ndarray) -> ActionArgs:
    """write_action's arguments after the action. lo, hi: the action's bounds; base: the
    feedforward table the torques add to (MODE_TORQUE)."""
    target = buf.MP if mode == MODE_MUSCLE else buf.T
    return ActionArgs(int(mode), np.array([lo, hi], dtype=np.float64), base, target, buf.P, buf.S, gate,
                      int(sub_steps))


def rows_ahead(buf: L.Buffers, sub_steps: int) -> np.ndarray:
    """The table rows the coming sub-steps interpolate between (every row when sub_steps is 0)."""
    i0, count = _rows_window(buf.P, buf.S, int(sub_steps))
    return (i0 + np.arange(count)) % int(buf.P[L.TABLE_N])


# -- the ledger -------------------------------------------------------------------------
def supply_energy(buf: L.Buffers) -> float:
    """Hydraulic supply energy drawn since the buffers were filled, J."""
    return float(buf.ACC[:, LG.A_SUPPLY].sum())


def ledger(buf: L.Buffers, qvel) -> dict:
    """The ledger totals over all actuators, J (actuators/ledger.TERMS), as at a run's end: the
    last step's work, which the next control step would book, added at the velocity the fluid
    side computed its torques at (mechanical_applied) and at the one MuJoCo integrated them
    with (mechanical_integrated; qvel: MjData's now), as robot/run.py books a walk's last step."""
    tot = buf.ACC.sum(axis=0) + pending_mujoco_work(buf, qvel).sum(axis=0)
    return {name: float(tot[i]) for i, name in enumerate(LG.TERMS)}


# -- compiled, per environment step ------------------------------------------------------
@jit
def clip(x, lo, hi):
    return lo if not x > lo else (hi if x > hi else x)   # NaN -> lo


@jit
def _rows_window(P, S, sub_steps):
    """(first, count) of the gait-table rows the coming `sub_steps` interpolate between
    (robot/layout.table_rows: rows floor(phase n) and the next), with a row of margin each
    side; rows are taken modulo the table's length n (the window may wrap around the
    cycle's end). (0, n), every row, where sub_steps is unknown (0)."""
    n = int(P[L.TABLE_N])
    if sub_steps <= 0:
        return 0, n
    dt, rate = P[L.DT], P[L.RATE]
    p0 = L.phase_at(P, S[L.S_STEP])
    i0 = int(p0 * n) - 1
    i1 = int((p0 + rate * (sub_steps - 1) * dt) * n) + 2
    count = i1 - i0 + 1
    return i0 % n, (count if count < n else n)


@jit
def write_action(action, mode, bounds, base, target, P, S, gate, sub_steps):
    """The action into the step's inputs, after `begin_step(S, gate, sub_steps)` (one call for
    both; where sub_steps is unknown, 0, the physics' step calls begin_step itself). The
    arguments after the action are action_args' (ActionArgs). Returns begin_step's value, and
    writes nothing unless it is 0.0. MODE_TORQUE: joint torques (N m) into the gait table's
    (target: T) feedforward rows the coming sub-steps read, on top of `base` (the gait's own
    feedforward for "residual", zeros for "torque"); MODE_MUSCLE: the muscles' (target: MP)
    valve commands (12 pressures, Pa, then 12 recruitment levels, fibers). Each clipped to
    [bounds[0], bounds[1]]."""
    if sub_steps > 0:
        stray = begin_step(S, gate, sub_steps)
        if stray != 0.0:
            return stray
    if mode == MODE_MUSCLE:
        for k in range(12):
            target[k, L.M_CMD_P] = clip(action[k], bounds[0, k], bounds[1, k])
            target[k, L.M_CMD_N] = clip(action[12 + k], bounds[0, 12 + k], bounds[1, 12 + k])
        return 0.0
    i0, count = _rows_window(P, S, sub_steps)
    n = target.shape[0]
    for j in range(6):
        a = clip(action[j], bounds[0, j], bounds[1, j])
        for r in range(count):
            i = (i0 + r) % n
            target[i, L.T_FF + j] = base[i, j] + a
    return 0.0


@jit
def read_out(out, muscle, qpos, qvel, pstate, sdata, xpos, SB, ACC, rate, qadr, dadr, act_adr, touch, legs, root,
             time, last, power_weight, torso_z0, fall_z, capsule_r):
    """Every observation into `out` (api/env's _OBS_* order), and the step's reward and fall:
    reward = (forward travel - power_weight x supply energy) / elapsed time since `last`
    (x, supply J, time), which it updates. `rate`: gait cycles per second (the phase
    observation). Returns (reward, fallen)."""
    c = 0
    for j in range(6):
        out[c + j] = qpos[qadr[j]]
        out[c + 6 + j] = qvel[dadr[j]]
    c += 12
    for i in range(act_adr.shape[0]):
        out[c + i] = pstate[act_adr[i]]
    c += act_adr.shape[0]
    if muscle:
        for k in range(12):
            out[c + k] = SB[k, BS_N_ACT]
        c += 12
    out[c], out[c + 1] = sdata[touch[0]], sdata[touch[1]]
    out[c + 2], out[c + 3] = qvel[root[0]], qvel[root[1]]
    z = qpos[root[1]] + torso_z0
    out[c + 4] = z
    ph = rate * time
    ph = 2.0 * math.pi * (ph - math.floor(ph))
    out[c + 5], out[c + 6] = math.sin(ph), math.cos(ph)
    supply = 0.0
    for a in range(ACC.shape[0]):
        supply += ACC[a, LG.A_SUPPLY]
    x = qpos[0]
    dt = time - last[2]
    reward = ((x - last[0]) - power_weight * (supply - last[1])) / dt if dt > 0.0 else 0.0
    last[0], last[1], last[2] = x, supply, time
    fallen = z < fall_z
    for b in range(legs.shape[0]):
        if xpos[legs[b], 2] < capsule_r:
            fallen = True
    return reward, fallen
