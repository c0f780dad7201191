"""A dm_control environment of the biped: `mckibben_biped.env.load(task="walk", actuation="bundle")`.

The standard interface for control and learning research (dm_env): `load()` returns a
`dm_control.rl.control.Environment` (`BipedEnvironment`, below) built from `BipedPhysics` (a
dm_control `Physics` with named accessors for what this robot has: api/env_physics.py, which
also says how its process-global control callback stays installed between steps, and why that
is safe) and `WalkTask` (the reward, the episode's end and its start: api/env_task.py). Every
name those modules and api/env_specs.py export is importable from here too.

* Actions (`action=`):
  - "torque" (default): per-joint torque demands (N m, JOINTS order, bounded by the
    actuators' design capacity, margin x sizing torque). The demand goes through the same
    allocation as in a walk: torque / moment arm onto the agonist, recruitment, pressure
    command, valve, ledger (or, for cylinders, the pressure difference command);
  - "residual": the same demands added to the gait's own controller (PD + feedforward on
    the reference), so a zero action walks the gait;
  - "muscle" (muscle schemes): the valve commands of each of the 12 muscles, 24 numbers:
    first the 12 pressure commands (Pa, in [p_t, p_supply]) for the proportional valves,
    then the 12 recruitment levels (fibers, 0 to N, rounded to the nearest) for the on/off
    valves, which follow them with their switching time and least dwell. Muscle k is
    joint k // 2, flexor (even k) or extensor (odd k). No controller or allocation runs;
    the bundle step, the idle fibers and the ledger are those of a walk
    (actuators/bundle.step_bundle_commanded).
* Observations: joint angles (rad) and velocities (rad/s), actuator pressures (Pa: the 12
  muscles' manifold pressures, or the 6 cylinders' pressure differences), active fibers
  per muscle (muscle schemes), foot normal forces (N, right, left), torso velocity (m/s, x
  and z), torso height (m) and the gait phase (sin, cos).
* Reward per control step: forward speed (m/s, the torso's mean over the step) minus
  `power_weight` x the mean hydraulic supply power over the step (W), from the run's own
  ledger accumulators. The default weight 1/(m g) makes the reward v (1 - COT) for a
  steady walk: positive only while the cost of transport is below 1.
* An episode ends (discount 0) when the robot falls (robot/run.py's rule), or at
  `time_limit` seconds (discount 1).
"""
from __future__ import annotations

import mujoco
from dm_control.rl import control

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.robot import model as robot_model
from mckibben_biped.robot.run import SCHEMES, RunConfig

# the names this module held before it was split into env_specs, env_physics and env_task stay
# importable from here (tests, api/env_bench.py and user code reach them as env.<name>)
from mckibben_biped.actuators.bundle import BS_N_ACT  # noqa: F401
from mckibben_biped.gaits import JOINTS, load_gait  # noqa: F401
from mckibben_biped.robot import env_step as ES  # noqa: F401
from mckibben_biped.robot.binding import Binding, BindingError  # noqa: F401
from mckibben_biped.robot.results import G  # noqa: F401
from mckibben_biped.robot.run import CAPSULE_RADIUS_M, FALL_TORSO_Z_M, fill_buffers, initial_state, is_cylinder  # noqa: F401
from mckibben_biped.env_physics import _NO_ACTUATION, _RESIDENT, BipedPhysics  # noqa: F401
from mckibben_biped.env_specs import (_OBS_CYLINDER, _OBS_MUSCLE, ACTIONS, MUSCLES, action_bounds,  # noqa: F401
                                      action_spec, observation_dict, observation_layout, torque_limits)
from mckibben_biped.env_task import _START_STATE, WalkTask, _EpisodeStart  # noqa: F401

TASKS = ("walk",)


class BipedEnvironment(control.Environment):
    """dm_control's `Environment`, whose `close()` also uninstalls the physics' control
    callback (which otherwise stays installed between steps; `with env:` closes at the end).

    Its `reset()` is dm_control's, but for an episode that restores the first one's start
    (every later one: WalkTask.initialize_episode), the physics skips dm_control's
    mj_resetData and forward pass before it, which the restore and after_reset's forward pass
    overwrite (the same MjData for the episode; `tests/api/test_env_callbacks.py` checks it)."""

    def reset(self):
        task, physics = self.task, self.physics
        # Only WalkTask's own initialize_episode restores every integration input: a subclass
        # that overrides it gets dm_control's full reset. So does a model that lets trees
        # sleep (mjENBL_SLEEP): the integration state does not hold which trees are asleep.
        own_start = isinstance(task, WalkTask) and \
            type(task).initialize_episode is WalkTask.initialize_episode
        sleeps = bool(physics._m.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP)
        physics._restart = own_start and not sleeps and task.restores(physics)
        try:
            return super().reset()
        finally:
            physics._restart = False

    def close(self):
        self.physics.release()
        super().close()


_ROBOTS: dict = {}   # one validated RobotModel per (file, compiled): loading sizes the muscles


def load(task: str = "walk", actuation: str = "bundle", *, action: str = "torque", gait: str = "walk",
         fibers: int = RunConfig.fibers, supply_Pa: float = RunConfig.supply_Pa,
         control_timestep: float = 0.01, time_limit: float = 20.0,
         power_weight: float | None = None, model: str | None = None, compiled: bool = True,
         random=None, flat_observation: bool = False) -> control.Environment:
    """The biped as a dm_control environment.

    Parameters
    ----------
    task : str
        "walk" (the only task: walk forward from the gait's first pose).
    actuation : str
        "bundle", "single" or "cylinder".
    action : str
        "torque" (per-joint torque demands, N m), "residual" (added to the gait's controller)
        or "muscle" (per-muscle pressure commands, Pa, and recruitment levels, fibers; muscle
        schemes only).
    gait : str
        The gait whose first pose starts an episode (and whose controller "residual" uses).
    fibers : int
        Fibers per bundle; default and range those of RunConfig.fibers
        (actuators/bundle.BundleParams.n_fibers).
    supply_Pa : float
        Supply pressure, Pa gauge (SI, as everywhere in the library; convert psi with
        mckibben_biped.actuators.units.psi_to_Pa); default and range those of
        RunConfig.supply_Pa (the design supply, 300 psi; 10 psi to the fibers' rating).
    control_timestep : float
        Seconds per environment step, a multiple of the 1 ms physics step.
    time_limit : float
        Episode length, s.
    power_weight : float, optional
        Reward weight of the supply power, (m/s) per W; default 1/(m g).
    model : str, optional
        Another MJCF of the robot (same names as the built-in one).
    compiled : bool
        Compiled callbacks (native speed) or the plain-Python reference ones (slow).
    random : int or numpy.random.RandomState, optional
        Seed of the task's random state (the task itself is deterministic).
    flat_observation : bool
        Concatenate the observations into one vector (dm_control's option).

    Returns
    -------
    BipedEnvironment
        A `dm_control.rl.control.Environment`; `close()` (or leaving `with env:`) uninstalls its
        control callback.
    """
    if task not in TASKS:
        raise InputError("task", task, " | ".join(TASKS))
    if action not in ACTIONS:
        raise InputError("action", action, " | ".join(ACTIONS))
    if actuation not in SCHEMES:
        raise InputError("actuation", actuation, " | ".join(SCHEMES))
    if not (0.0 < time_limit <= 3600.0):
        raise InputError("time_limit", time_limit, "(0, 3600] s")
    cfg = RunConfig(gait=gait, actuation=actuation, fibers=fibers, supply_Pa=supply_Pa, model=model,
                    compiled=compiled).validate()
    if not (0.0 < control_timestep <= 1.0):
        raise InputError("control_timestep", control_timestep, "(0, 1] s, a multiple of the physics step")
    task = WalkTask(cfg, action, power_weight, random)
    key = (str(model or robot_model.default_model_path()), compiled)
    if key not in _ROBOTS:
        _ROBOTS[key] = robot_model.load(model)
    physics = BipedPhysics.from_robot(_ROBOTS[key], compiled=compiled)
    try:
        env = BipedEnvironment(physics, task, control_timestep=control_timestep, time_limit=time_limit,
                                  flat_observation=flat_observation, legacy_step=False)
    except ValueError as e:   # dm_control: not a multiple of the physics step
        raise InputError("control_timestep", control_timestep,
                         f"a multiple of the physics step {physics.timestep():g} s", hint=str(e)) from None
    task.sub_steps = int(round(env.control_timestep() / physics.timestep()))
    task.flat = flat_observation
    return env
