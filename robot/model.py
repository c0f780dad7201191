"""Load and validate the biped MJCF; derive the actuation design from its numerics.

Everything the callbacks need about the model is gathered here once: joint
addresses, actuator ids, moment arms from the tendon coefficients, the muscle
strain map and the actuator sizing. A model that lacks an expected joint, tendon
or actuator is refused with one clear line naming the file and the element.

The MJCF's `<actuator>` block declares the robot's 18 actuators (names, transmission:
tendon or joint, gear); the model the runs step has no MuJoCo actuator. `load` reads each
declaration's transmission from the MjSpec, deletes the declarations and compiles the rest
(`run_spec`): the control step (robot/step_logic.py) computes each actuator's length and
velocity from the tendon or joint itself and hands the generalized forces to MuJoCo through
qfrc_applied. MuJoCo's force actuators cost mj_step about 0.9 us of 9.6 (standing pose: their
transmission, moment matrix, forces and qfrc_actuator) for forces the step computed anyway.
The package's actuator ids are the declarations' order (`RobotModel.nact`, 18); MuJoCo's
m.nu of the run model is 0. robot/native_model.py turns the same declarations into native
MuJoCo actuators.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.cylinder import DEFAULT_MARGIN, size_area
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams, validate_fiber
from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot.layout import NACT

SIDES = ("flexor", "extensor")
KINDS = ("hip", "knee", "ankle")
ROOT_JOINTS = ("rootx", "rootz", "rooty")   # slide x, slide z, hinge pitch (+ = lean forward)
DESIGN_SUPPLY_PA = 2.0684271879505082e6  # 300 psi: the supply the actuators are sized for


def default_model_path() -> Path:
    return Path(str(resources.files("mckibben_biped.mjcf").joinpath("biped.xml")))


@dataclass(frozen=True)
class MuscleDesign:
    """The equivalent single muscle on one side of a joint (a bundle splits it in N)."""

    fiber: FiberParams
    eps0: float      # strain at tendon length 0 (joint angle 0)
    moment_arm_m: float


@dataclass
class RobotModel:
    path: str
    model: mujoco.MjModel         # the run model: the MJCF without its actuator declarations
    joint_qadr: np.ndarray        # (6,) qpos address per JOINTS entry
    joint_dofadr: np.ndarray      # (6,)
    joint_range: np.ndarray       # (6, 2)
    muscle_act: np.ndarray        # (6, 2) actuator id: [:,0] flexor, [:,1] extensor
    cylinder_act: np.ndarray      # (6,)
    moment_arm_m: np.ndarray      # (6,) from the tendon coefficients
    sizing_torque_Nm: np.ndarray  # (6,)
    muscles: list = field(default_factory=list)   # 12 MuscleDesign, index 2*j + side
    mass_kg: float = 0.0
    design_supply_Pa: float = DESIGN_SUPPLY_PA
    margin: float = DEFAULT_MARGIN
    root_qadr: np.ndarray = None  # rootx, rootz, rooty
    torso_body: int = 0
    foot_geoms: tuple = ()
    leg_bodies: np.ndarray = None  # (6,) thigh/shank bodies whose origins mark hips and knees
    touch_adr: tuple = ()          # sensordata address of the right and left foot touch sensors
    # The declared actuators, package ids 0 .. nact-1 in the MJCF's order (MuJoCo's order were
    # they MuJoCo actuators): each acts on one joint dof, through a fixed tendon or the joint.
    actuator_names: tuple = ()
    act_tendon: np.ndarray = None   # (nact,) tendon id, or -1 for a joint transmission
    act_qadr: np.ndarray = None     # (nact,) qpos address of the joint it acts on
    act_dofadr: np.ndarray = None   # (nact,) dof address of that joint
    act_gear: np.ndarray = None     # (nact,) gear: length = gear x tendon length (1) or x joint angle
    act_moment: np.ndarray = None   # (nact,) generalized force per N of actuator force: gear x tendon
    #                                 coefficient, or the gear (MuJoCo's actuator_moment)

    @property
    def nact(self) -> int:
        """The package's own actuator count (18): what its buffers, log and ledger hold per actuator."""
        return len(self.actuator_names)

    @property
    def torso_rest_z_m(self) -> float:
        """Where the MJCF puts the torso origin (the hips) above the floor, m: the rootz
        slide measures from here, so torso height = rootz + this."""
        return float(self.model.body_pos[self.torso_body, 2])

    def cylinder_area(self) -> np.ndarray:
        """Piston areas: design supply x area = margin x sizing force (actuators/cylinder.py)."""
        return np.array([size_area(self.sizing_torque_Nm[j] / self.moment_arm_m[j], self.design_supply_Pa,
                                   self.margin) for j in range(6)])


def _id(m, objtype, name, what, path):
    i = mujoco.mj_name2id(m, objtype, name)
    if i < 0:
        raise InputError(what, name, "an element of that name in the MJCF", path, "the model lacks it")
    return i


def _numeric(m, name, path, n=1):
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if i < 0:
        raise InputError("custom numeric", name, "present in <custom>", path)
    adr, size = m.numeric_adr[i], m.numeric_size[i]
    if size < n:
        raise InputError(f"numeric {name}", size, f"{n} values", path)
    return m.numeric_data[adr:adr + n].copy()


def load(path: str | Path | None = None, supply_Pa: float = DESIGN_SUPPLY_PA, margin: float = DEFAULT_MARGIN) -> RobotModel:
    """Compile (no callbacks installed yet: see robot/binding.py) and validate the model.

    supply_Pa is the design supply the actuators are sized at; a run may use another.
    """
    path = str(path or default_model_path())
    if not Path(path).is_file():
        raise InputError("--model", path, "an existing MJCF file", path)
    spec, decl = _declarations(path)
    if len(decl) != NACT:
        raise InputError("actuator declarations", len(decl), f"{NACT}: {{joint}}_flexor, {{joint}}_extensor and "
                         f"{{joint}}_cylinder for each of {', '.join(JOINTS)}", path)
    m = _compile(run_spec(spec), path)
    _check_integrator(m, path)
    J = mujoco.mjtObj.mjOBJ_JOINT
    qadr, dadr, rng = [], [], []
    for name in JOINTS:
        j = _id(m, J, name, "joint", path)
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise InputError(f"joint {name} type", int(m.jnt_type[j]), "hinge", path)
        qadr.append(m.jnt_qposadr[j]); dadr.append(m.jnt_dofadr[j]); rng.append(m.jnt_range[j])
    root = np.array([m.jnt_qposadr[_id(m, J, r, "joint", path)] for r in ROOT_JOINTS])
    if list(root) != [0, 1, 2]:
        raise InputError("root joints", list(root), "rootx, rootz, rooty as the first three qpos entries", path)
    if m.jnt_type[_id(m, J, "rooty", "joint", path)] != mujoco.mjtJoint.mjJNT_HINGE:
        raise InputError("joint rooty type", "not a hinge", "hinge (the torso's pitch on the boom)", path)
    arms, acts, cyl = [], [], []
    for jn in JOINTS:
        row = []
        for side in SIDES:
            tname = f"{jn}_{side}"
            t = _id(m, mujoco.mjtObj.mjOBJ_TENDON, tname, "tendon", path)
            if m.tendon_num[t] != 1:
                raise InputError(f"tendon {tname}", int(m.tendon_num[t]), "a fixed tendon on one joint", path)
            coef = float(m.wrap_prm[m.tendon_adr[t]])
            sign = -1.0 if side == "flexor" else 1.0
            if coef * sign <= 0:
                raise InputError(f"tendon {tname} coef", coef, f"{'< 0' if side == 'flexor' else '> 0'} "
                                 "(flexor length = -r q, extensor = +r q)", path)
            if side == "flexor":
                arms.append(abs(coef))
            row.append(_declared(decl, tname, path))
        acts.append(row)
        cyl.append(_declared(decl, f"{jn}_cylinder", path))
    sizing = np.array([_numeric(m, f"sizing_torque_{jn.split('_')[0]}", path)[0] for jn in JOINTS])
    window = _numeric(m, "strain_window", path, 2)
    rng = np.array(rng)
    robot = RobotModel(
        path=path, model=m, joint_qadr=np.array(qadr), joint_dofadr=np.array(dadr), joint_range=rng,
        muscle_act=np.array(acts), cylinder_act=np.array(cyl), moment_arm_m=np.array(arms),
        sizing_torque_Nm=sizing, mass_kg=float(np.sum(m.body_mass)), root_qadr=root,
        design_supply_Pa=supply_Pa, margin=margin,
        torso_body=_id(m, mujoco.mjtObj.mjOBJ_BODY, "torso", "body", path),
        foot_geoms=tuple(_id(m, mujoco.mjtObj.mjOBJ_GEOM, f"foot_{s}_geom", "geom", path) for s in "rl"),
        leg_bodies=np.array([_id(m, mujoco.mjtObj.mjOBJ_BODY, f"{b}_{s}", "body", path)
                             for s in "rl" for b in ("thigh", "shank", "foot")]))
    robot.touch_adr = tuple(int(m.sensor_adr[_id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"foot_{s}_touch", "sensor", path)])
                            for s in "rl")
    if m.nbody > 20:
        raise InputError("bodies", m.nbody, "<= 20 (the log holds 19 body poses)", path)
    _transmissions(robot, m, decl, path)
    _check_joints_plain(robot, m, path)
    robot.muscles = design_muscles(robot, window, supply_Pa, margin)
    return robot


# MuJoCo's integrators whose position update is qpos += qvel_{k+1} dt: with them the booked
# integrated work, tau_k qvel_{k+1} dt, is tau_k delta q along MuJoCo's own path
# (robot/step_logic.integrated_work). RK4 moves the joints by a blend of four stage velocities.
_ONE_STEP_INTEGRATORS = {mujoco.mjtIntegrator.mjINT_EULER: "Euler", mujoco.mjtIntegrator.mjINT_IMPLICIT: "implicit",
                         mujoco.mjtIntegrator.mjINT_IMPLICITFAST: "implicitfast"}


def _check_integrator(m, path):
    """Refuse an integrator under which the step's booking of the work MuJoCo does is not tau . delta q."""
    if int(m.opt.integrator) not in {int(i) for i in _ONE_STEP_INTEGRATORS}:
        raise InputError("option/integrator", mujoco.mjtIntegrator(int(m.opt.integrator)).name.removeprefix("mjINT_"),
                         " | ".join(_ONE_STEP_INTEGRATORS.values()), path,
                         "the work MuJoCo does is booked as tau_k qvel_{k+1} dt, its position update under these")


def _not_compiled(path, e: ValueError) -> InputError:
    """The one line for an MJCF that MuJoCo cannot parse or compile (its first line of error)."""
    return InputError("MJCF", path, "a model MuJoCo compiles", path, str(e).splitlines()[0])


def _compile(spec, path):
    try:
        return spec.compile()
    except ValueError as e:
        raise _not_compiled(path, e) from None


def _declarations(path: str):
    """(the file's MjSpec, its actuator declarations as [(name, trntype, target, gear)]),
    each declaration checked to be a plain force actuator (_check_plain)."""
    try:
        spec = mujoco.MjSpec.from_file(path)
    except ValueError as e:
        raise _not_compiled(path, e) from None
    decl = []
    for a in spec.actuators:
        _check_plain(a, path)
        decl.append((a.name, a.trntype, a.target, float(a.gear[0])))
    return spec, decl


def run_spec(spec):
    """The spec with its actuator declarations deleted (in place; returned): what the runs
    compile. Keyframes lose their ctrl, which had one entry per declaration."""
    for a in list(spec.actuators):
        spec.delete(a)
    for k in spec.keys:
        if len(k.ctrl):
            k.ctrl = np.zeros(0)
    return spec


def _declared(decl, name, path):
    for i, d in enumerate(decl):
        if d[0] == name:
            return i
    raise InputError("actuator", name, "an element of that name in the MJCF", path, "the model lacks it")


def _transmissions(robot: RobotModel, m, decl, path):
    """Each declaration's transmission on the run model: a tendon (one fixed tendon on one joint,
    gear 1: its length is the tendon's) or a hinge joint (length = gear x angle)."""
    _check_targets(robot, decl, path)
    T = mujoco.mjtObj.mjOBJ_TENDON
    ten, qadr, dadr, gear, moment = [], [], [], [], []
    for name, trn, target, g in decl:
        if trn == mujoco.mjtTrn.mjTRN_TENDON:
            t = _id(m, T, target, f"actuator {name} tendon", path)
            if m.tendon_num[t] != 1 or m.wrap_type[m.tendon_adr[t]] != mujoco.mjtWrap.mjWRAP_JOINT:
                raise InputError(f"actuator {name} tendon", target, "a fixed tendon on one joint", path)
            if g != 1.0:
                raise InputError(f"actuator {name} gear", g, "1 (a muscle's length is its tendon's)", path)
            j = int(m.wrap_objid[m.tendon_adr[t]])
            ten.append(t)
            moment.append(g * float(m.wrap_prm[m.tendon_adr[t]]))   # MuJoCo's moment: gear x ten_J
        elif trn == mujoco.mjtTrn.mjTRN_JOINT:
            j = _id(m, mujoco.mjtObj.mjOBJ_JOINT, target, f"actuator {name} joint", path)
            ten.append(-1)
            moment.append(g)
        else:
            raise InputError(f"actuator {name} transmission", str(trn), "a tendon or a joint", path)
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise InputError(f"actuator {name} joint type", int(m.jnt_type[j]), "hinge", path)
        qadr.append(int(m.jnt_qposadr[j]))
        dadr.append(int(m.jnt_dofadr[j]))
        gear.append(g)
    robot.actuator_names = tuple(d[0] for d in decl)
    robot.act_tendon, robot.act_qadr, robot.act_dofadr = np.array(ten), np.array(qadr), np.array(dadr)
    robot.act_gear, robot.act_moment = np.array(gear), np.array(moment)
    _check_roles(robot, m, decl, path)


def _check_targets(robot: RobotModel, decl, path):
    """Each declaration found by its name must act where the step assumes it does: a muscle
    {joint}_{flexor|extensor} on its own tendon (the one of that name), a cylinder
    {joint}_cylinder on its own joint."""
    for j, jn in enumerate(JOINTS):
        for s, side in enumerate(SIDES):
            name, trn, target, _ = decl[int(robot.muscle_act[j][s])]
            if trn != mujoco.mjtTrn.mjTRN_TENDON or target != name:
                raise InputError(f"actuator {name} tendon", target or "(none)",
                                 f'tendon="{name}" (a muscle acts on its own tendon)', path)
        name, trn, target, _ = decl[int(robot.cylinder_act[j])]
        if trn != mujoco.mjtTrn.mjTRN_JOINT or target != jn:
            raise InputError(f"actuator {name} joint", target or "(none)",
                             f'joint="{jn}" (a cylinder acts on its own joint)', path)


def _check_roles(robot: RobotModel, m, decl, path):
    """Each muscle's tendon on its joint's dof, the extensor's coef minus the flexor's (the
    joint's moment arm r), each cylinder's gear = r
    (the step's cylinder force is TAU / r, robot.moment_arm_m, and the hand-over applies gear x
    force). With the count checked (load: NACT declarations, each of the NACT names found),
    every actuator then acts on one of the six joint dofs, the ones step_logic.hand_over
    zeroes and owns."""
    for j, jn in enumerate(JOINTS):
        for a in robot.muscle_act[j]:
            if robot.act_dofadr[a] != robot.joint_dofadr[j]:
                t = int(robot.act_tendon[a])
                on = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.wrap_objid[m.tendon_adr[t]]))
                raise InputError(f"tendon {decl[a][0]} joint", on, f"{jn} (the joint its muscle is named for)", path)
        r = float(robot.moment_arm_m[j])
        ext = int(robot.muscle_act[j][1])
        if abs(float(robot.act_moment[ext])) != r:   # the step sizes both muscles' tensions by r
            raise InputError(f"tendon {jn}_extensor coef", float(robot.act_moment[ext]),
                             f"{r:g}, minus the flexor's coef (one moment arm per joint)", path)
        name, g = decl[int(robot.cylinder_act[j])][0], decl[int(robot.cylinder_act[j])][3]
        if g != r:
            raise InputError(f"actuator {name} gear", g, f"{r:g}, the joint's moment arm (|coef| of tendon "
                             f"{jn}_flexor): the step's cylinder force is torque / r", path)


def _check_plain(a, path):
    """Each declaration must be a plain force actuator, force = the control step's value: the
    step (robot/step_logic.py) computes every force and hands it to MuJoCo through qfrc_applied,
    so a gain, bias, dynamics, limit or actuator damping would be a force nothing applies."""
    off = mujoco.mjtLimited.mjLIMITED_FALSE
    limited = any(lim == mujoco.mjtLimited.mjLIMITED_TRUE or (lim != off and rng[0] < rng[1])
                  for lim, rng in ((a.ctrllimited, a.ctrlrange), (a.forcelimited, a.forcerange),
                                   (a.actlimited, a.actrange)))
    ok = (a.gaintype == mujoco.mjtGain.mjGAIN_FIXED and a.gainprm[0] == 1.0
          and a.biastype == mujoco.mjtBias.mjBIAS_NONE and a.dyntype == mujoco.mjtDyn.mjDYN_NONE
          and a.actdim <= 0 and not limited and not np.any(np.asarray(a.damping)) and not np.any(np.asarray(a.armature)))
    if not ok:
        raise InputError(f"actuator {a.name}", "not a plain force actuator",
                         'gaintype="fixed" gainprm="1" biastype="none" dyntype="none", no limits', path)


def _check_joints_plain(robot: RobotModel, m, path):
    """The actuated joints must not limit or gravity-compensate actuator force: MuJoCo would
    clamp qfrc_actuator at actuatorfrcrange and add gravity compensation to it, but never
    touches qfrc_applied, where the step hands its forces over (there is no qfrc_actuator)."""
    for j, jn in enumerate(JOINTS):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jn)
        if m.jnt_actfrclimited[jid]:
            raise InputError(f"joint {jn} actuatorfrclimited", "true", 'actuatorfrclimited="false" (the step '
                             "hands its forces over in qfrc_applied, which MuJoCo does not clamp)", path)
        if m.jnt_actgravcomp[jid]:
            raise InputError(f"joint {jn} actuatorgravcomp", "true", 'actuatorgravcomp="false" (MuJoCo would '
                             "add gravity compensation to qfrc_actuator only, which the run model has none of)", path)


def design_muscles(robot: RobotModel, window, supply_Pa: float, margin: float) -> list:
    """Size each joint's equivalent muscle from its sizing torque and strain window.

    The fiber family is the paper's (actuators/presets.py) with its area scaled per joint:
    kF and the free-strain fit carry over unchanged.

    Length: the strain window spans the joint's range: l0 = r (q_hi - q_lo) / (e_hi - e_lo).
    Area: the muscle's capacity at supply pressure and mid-window strain meets
    margin * sizing torque / r. Blocked force scales with area, free strain does not.
    """
    paper = FiberParams()
    e_lo, e_hi = float(window[0]), float(window[1])
    out = []
    for j in range(6):
        r = robot.moment_arm_m[j]
        q_lo, q_hi = robot.joint_range[j]
        l0 = r * (q_hi - q_lo) / (e_hi - e_lo)
        e_mid = 0.5 * (e_lo + e_hi)
        fiber = FiberParams(r0_m=paper.r0_m, l0_m=l0, alpha0_deg=paper.alpha0_deg,
                            blocked_force_fit=paper.blocked_force_fit, free_strain_fit=paper.free_strain_fit,
                            fit_min_Pa=paper.fit_min_Pa, rating_Pa=paper.rating_Pa)
        cap = K.tuned_force(supply_Pa, e_mid, fiber.r0_m, fiber.alpha0_rad,
                            fiber.blocked_force_fit.as_array(), fiber.free_strain_fit.as_array())
        need = margin * robot.sizing_torque_Nm[j] / r
        fiber = fiber.scaled(need / cap)
        validate_fiber(fiber, robot.path)
        # flexor: length -r q, strain rises with q; at q_lo it sits at e_lo.
        eps0_flex = e_lo + r * (0.0 - q_lo) / l0
        eps0_ext = e_lo + r * (q_hi - 0.0) / l0
        out.append(MuscleDesign(fiber, eps0_flex, r))
        out.append(MuscleDesign(fiber, eps0_ext, r))
    return out

