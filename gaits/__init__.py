"""What the robot's joints should do: periodic gait cycles.

    load_gait("walk")                 # embedded generator preset (no data file)
    load_gait("opensim")              # shared subject01 trial (CC BY 3.0, OpenSim project)
    load_gait("my_gait.csv")          # gaits.csv_format
    load_gait("trial_IK.mot")         # OpenSim kinematics (+ trial_grf.mot beside it, or grf=FILE)

Every source gives a `GaitCycle`; play it with `.sample(t, speed_scale)` or
export a dense `.table(n)` for compiled playback.
"""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.actuators.errors import InputError
from .checks import check_cycle, check_joint_ranges
from .csv_format import read_gait_csv, write_gait_csv
from .generator import PRESETS, LegGeometry, generate, preset
from .opensim import default_trial_dir, grf_name, load_default_trial, load_opensim, load_opensim_moments
from .reference import JOINTS, GaitCycle

__all__ = ["JOINTS", "GaitCycle", "LegGeometry", "PRESETS", "GAIT_NAMES", "load_gait", "generate", "preset",
           "read_gait_csv", "write_gait_csv", "load_opensim", "load_opensim_moments", "default_trial_dir",
           "check_cycle", "check_joint_ranges", "grf_name"]

GAIT_NAMES = (*PRESETS, "opensim")


def load_gait(name_or_path: str, geometry: LegGeometry | None = None, grf=None) -> GaitCycle:
    """A gait by preset name, "opensim", or a .csv / .mot / .sto path.

    geometry only applies to the generator presets (None: LegGeometry()
    with the preset's hip height). grf: the ground-reaction .mot of an OpenSim
    kinematics file (None: exactly grf_name(path) beside it, if present).
    """
    key = str(name_or_path)
    if grf is not None and Path(key).suffix.lower() not in (".mot", ".sto"):
        raise InputError("--grf", str(grf), "only with an OpenSim .mot/.sto gait", source=str(grf))
    if key in PRESETS:
        return preset(key, geometry)
    if key == "opensim":
        return load_default_trial()
    p = Path(key)
    ext = p.suffix.lower()
    if p.is_file() and ext == ".csv":
        return read_gait_csv(p)
    if p.is_file() and ext in (".mot", ".sto"):
        return load_opensim(p, grf)
    accepted = ", ".join(GAIT_NAMES) + ", or an existing .csv/.mot/.sto file"
    hint = "file not found" if ext in (".csv", ".mot", ".sto") else ""
    if p.is_file():
        hint = f"unknown file type {ext!r}"
    raise InputError("gait", key, accepted, source=key if ext else None, hint=hint)
