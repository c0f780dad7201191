"""What the robot's joints should do: periodic gait cycles.

    load_gait("walk")                 # embedded generator preset (no data file)
    load_gait("opensim")              # shared subject01 trial (CC BY 3.0, OpenSim project)
    load_gait("my_gait.csv")          # gaits.csv_format
    load_gait("trial_IK.mot")         # OpenSim kinematics (+ trial_grf.mot beside it, or grf=FILE)

Every source gives a `GaitCycle`; play it with `.sample(t, speed_scale)` or
export a dense `.table(n)` for compiled playback. A generated gait (a preset) is built
once per process and set of inputs (gaits/cache.py).
"""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.actuators.errors import InputError
from .checks import check_cycle, check_joint_ranges
from .csv_format import read_gait_csv, write_gait_csv
from . import cache, retarget
from .generator import PRESETS, LegGeometry, for_speed, generate, preset
from .opensim import default_trial_dir, grf_name, load_default_trial, load_opensim, load_opensim_moments
from .reference import JOINTS, GaitCycle

__all__ = ["JOINTS", "GaitCycle", "LegGeometry", "PRESETS", "GAIT_NAMES", "load_gait", "generate", "preset",
           "for_speed", "retarget", "PELVIS_TILT",
           "read_gait_csv", "write_gait_csv", "load_opensim", "load_opensim_moments", "default_trial_dir",
           "check_cycle", "check_joint_ranges", "grf_name"]

GAIT_NAMES = (*PRESETS, "opensim")


PELVIS_TILT = ("auto", "on", "off")


def load_gait(name_or_path: str, geometry: LegGeometry | None = None, *, speed_m_s: float | None = None,
              step_length_m: float | None = None, pelvis_tilt: str = "auto", thigh_m: float | None = None,
              shank_m: float | None = None, grf=None) -> GaitCycle:
    """A gait by preset name, "opensim", or a .csv / .mot / .sto path, as the robot plays it.

    Generated gaits (the presets): speed_m_s replaces the preset's speed and step_length_m
    the step that follows from it (gaits.generator.for_speed); geometry, if given, replaces
    the whole default leg geometry, hip height included.
    Human trials (.mot/.sto, "opensim"): heel strikes from ground reactions or kinematics,
    all cycles averaged, retargeted to the robot at their Froude-scaled speed
    (gaits.retarget). pelvis_tilt: auto (used when the file has it) | on | off; thigh_m,
    shank_m: the subject's segments (default subject01's: 0.455 m and 0.425 m).
    grf: the ground-reaction .mot of an OpenSim kinematics file (None: exactly
    grf_name(path) beside it, if present).
    CSV gaits are in robot joints already and play as written.
    """
    key = str(name_or_path)
    if grf is not None and Path(key).suffix.lower() not in (".mot", ".sto"):
        raise InputError("--grf", str(grf), "only with an OpenSim .mot/.sto gait", source=str(grf))
    if pelvis_tilt not in PELVIS_TILT:
        raise InputError("--pelvis-tilt", pelvis_tilt, " | ".join(PELVIS_TILT))
    human = key == "opensim" or Path(key).suffix.lower() in (".mot", ".sto")
    if (speed_m_s is not None or step_length_m is not None) and key not in PRESETS:
        raise InputError("--speed/--step-length", key, "a generated gait (" + ", ".join(PRESETS) + ")",
                         hint="a recorded gait plays at its own speed; use --speed-scale to change it")
    if (pelvis_tilt != "auto" or thigh_m is not None or shank_m is not None) and not human:
        raise InputError("--pelvis-tilt/--thigh-m/--shank-m", key, "a human trial (opensim or a .mot/.sto file)")
    if key in PRESETS:
        # generated once per process and set of inputs (gaits/cache.py)
        def build():
            if speed_m_s is None and step_length_m is None:
                return preset(key, geometry)
            v = PRESETS[key]["speed_m_s"] if speed_m_s is None else speed_m_s
            return for_speed(v, step_length_m, geometry, name=key)
        return cache.generated(key, geometry, speed_m_s, step_length_m, build)
    opts = {"include_pelvis_tilt": {"auto": "auto", "on": True, "off": False}[pelvis_tilt]}
    if thigh_m is not None:
        opts["thigh_m"] = thigh_m
    if shank_m is not None:
        opts["shank_m"] = shank_m
    if key == "opensim":
        return retarget.to_robot(load_default_trial(**opts), name="opensim")
    p = Path(key)
    ext = p.suffix.lower()
    if p.is_file() and ext == ".csv":
        return read_gait_csv(p)
    if p.is_file() and ext in (".mot", ".sto"):
        return retarget.to_robot(load_opensim(p, grf, name=p.stem, **opts))
    accepted = ", ".join(GAIT_NAMES) + ", or an existing .csv/.mot/.sto file"
    hint = "file not found" if ext in (".csv", ".mot", ".sto") else ""
    if p.is_file():
        hint = f"unknown file type {ext!r}"
    raise InputError("gait", key, accepted, source=key if ext else None, hint=hint)
