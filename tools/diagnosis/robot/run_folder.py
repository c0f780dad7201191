"""Robot run folders for the sim-to-real diagnosis: reading, validation, replay config, features.

A run folder is what `mckibben walk --out` writes (run.json, timeseries.parquet or
timeseries.csv, summary.json optional). Only the documented replay fields of
run.json["config"] are used to rebuild the nominal simulation (REPLAY_FIELDS); its
`model` and its effect fields are never read back, since they are what is diagnosed.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot.run import RunConfig, SCHEMES, config_kwargs, is_cylinder

# The circuit's settings (return pressure, oil stiffness, fiber valve switching time and dwell,
# the recruitment's demand filter) are part of the run as designed, not effects: a replay
# without them is another circuit, whose recruitment switches at other instants.
CIRCUIT_FIELDS = ("tank_Pa", "bulk_modulus_Pa", "switch_time_s", "min_dwell_s", "demand_filter_s")
REPLAY_FIELDS = ("gait", "actuation", "fibers", "supply_Pa", "duration_s", "speed_scale",
                 "hysteresis_band", "boom_pitch", "speed_m_s", "step_length_m", "pelvis_tilt",
                 "thigh_m", "shank_m") + CIRCUIT_FIELDS
SIDES = ("flexor", "extensor")
LEGS = {"r": ("hip_r", "knee_r", "ankle_r"), "l": ("hip_l", "knee_l", "ankle_l")}
STANCE_FORCE_N = 20.0
N_BINS = 50                 # the cycle in 2 % bins
MIN_CYCLES = 3              # fewer whole cycles than this: no train / held-out split possible
# A fall truncates the log at the fall (robot/run.py: hips below 0.55 m or a leg capsule on the
# floor). The collapse starts earlier: in the generator's fallen runs the summed hip and knee
# tracking error left its walking level (0.2-0.3 rad) 0.75 s before the fall and the torso
# pitched over in the last 0.25 s. The analysis keeps the whole cycles that end at least
# FALL_MARGIN_S before the fall; those of a walking robot, the same rule for any run.
FALL_MARGIN_S = 1.0

_JOINT_COL = re.compile(r"^([A-Za-z0-9_]+)\.angle_rad$")
_MUSCLE_COL = re.compile(r"^([A-Za-z0-9_]+)\.(flexor|extensor|cylinder)\.")


def leg_of(joint: str) -> str:
    return joint.rsplit("_", 1)[1]


@dataclass
class RobotLog:
    """One validated run folder."""

    folder: Path
    ts_file: Path
    record: dict
    cols: dict
    cfg: RunConfig                      # the replay config (REPLAY_FIELDS only, duration from the log)
    period_s: float                     # one gait cycle as played: run.json gait period / speed_scale
    dt: float
    muscles: tuple                      # ("flexor", "extensor") or ("cylinder",)
    has_flow: bool
    has_power: bool
    has_fibers: bool
    has_force: bool
    notices: list = field(default_factory=list)
    summary: dict | None = None
    fall_time_s: float | None = None    # where the log ends in a fall (summary.json), else None

    @property
    def usable_s(self) -> float:
        """The part of the log the analysis may use: all of it, or up to FALL_MARGIN_S before a fall."""
        t_end = float(self.cols["time_s"][-1] + self.dt)
        return t_end if self.fall_time_s is None else max(0.0, min(t_end, self.fall_time_s) - FALL_MARGIN_S)

    @property
    def usable_cycles(self) -> int:
        return int(math.floor(self.usable_s / self.period_s + 1e-6))

    @property
    def supply_Pa(self) -> float:
        return self.cfg.supply_Pa


def _ts_name(folder: Path) -> Path:
    p = folder / "timeseries.parquet"
    return p if p.is_file() else folder / "timeseries.csv"


def load_log(run_dir) -> RobotLog:
    """Read and check a run folder; every refusal names the file and the field."""
    from mckibben_biped.tools.io.run_dir import read_run

    folder = Path(run_dir)
    if not folder.is_dir():
        raise InputError("run folder", str(folder), "an existing folder with run.json", str(folder))
    record, cols = read_run(folder)
    ts = _ts_name(folder)
    rj = str(folder / "run.json")
    notices = []
    conf = record.get("config")
    if not isinstance(conf, dict):
        raise InputError("config", conf, "an object with the run's RunConfig fields", rj)
    for k in ("gait", "actuation"):
        if k not in conf:
            raise InputError(f"config.{k}", None, "present", rj)
    kw = {k: v for k, v in config_kwargs(conf).items() if k in REPLAY_FIELDS and v is not None}
    for k in ("fibers",):
        if k in kw:
            if isinstance(kw[k], bool) or not isinstance(kw[k], (int, float)) or int(kw[k]) != kw[k]:
                raise InputError(f"config.{k}", kw[k], "an integer", rj)
            kw[k] = int(kw[k])
    for k in ("supply_Pa", "duration_s", "speed_scale", "hysteresis_band") + CIRCUIT_FIELDS:
        if k in kw:
            if isinstance(kw[k], bool) or not isinstance(kw[k], (int, float)) or not math.isfinite(kw[k]):
                raise InputError(f"config.{k}", kw[k], "a finite number", rj)
            kw[k] = float(kw[k])
    if conf.get("actuation") not in SCHEMES:
        raise InputError("config.actuation", conf.get("actuation"), " | ".join(SCHEMES), rj)
    dflt = RunConfig()
    if "valve_tau_s" in conf and conf["valve_tau_s"] != dflt.valve_tau_s:
        notices.append(f"config.valve_tau_s = {conf['valve_tau_s']} is not replayed (default "
                       f"{dflt.valve_tau_s} s used): it is not one of the replay fields")
    # --- the time series
    for k, v in cols.items():
        v = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(v)):
            raise InputError(f"column {k}", "non-finite value", "finite numbers", str(ts))
        cols[k] = v
    _check_signs(cols, str(ts))
    t = cols["time_s"]
    if t.size < 100:
        raise InputError("rows", int(t.size), ">= 100 samples", str(ts))
    dts = np.diff(t)
    dt = float(np.median(dts))
    if not (dt > 0) or np.any(dts <= 0) or np.max(np.abs(dts - dt)) > 0.01 * dt:
        raise InputError("column time_s", "non-uniform or non-increasing", "uniformly sampled, increasing", str(ts))
    ts_rec = record.get("timestep_s")
    if ts_rec is not None and (isinstance(ts_rec, bool) or not isinstance(ts_rec, (int, float))
                               or not math.isfinite(ts_rec)):
        raise InputError("timestep_s", ts_rec, "a number of seconds", rj)
    if ts_rec is not None and abs(float(ts_rec) - dt) > 1e-3 * dt:
        raise InputError("timestep_s", ts_rec, f"the time series' sample interval {dt:g} s", rj)
    # unknown joints: a joint-like column the model does not have
    for k in cols:
        mm = _JOINT_COL.match(k) or _MUSCLE_COL.match(k)
        if mm and mm.group(1) not in JOINTS:
            raise InputError(f"column {k}", mm.group(1), "a joint of the model: " + ", ".join(JOINTS), str(ts),
                             "unknown joint")
    # actuation vs columns
    act = conf["actuation"]
    cyl = is_cylinder(act)   # both cylinder schemes log the one cylinder per joint
    muscles = ("cylinder",) if cyl else SIDES
    other = SIDES if cyl else ("cylinder",)
    for jn in JOINTS:
        need = [f"{jn}.angle_rad"] + [f"{jn}.{s}.pressure_Pa" for s in muscles]
        for c in need:
            if c not in cols:
                has_other = any(f"{jn}.{s}.pressure_Pa" in cols for s in other)
                if has_other and c.endswith("pressure_Pa"):
                    raise InputError("config.actuation", act, f"the scheme whose pressure columns the time series "
                                     f"holds ({'cylinder' if not cyl else 'bundle or single'})", rj,
                                     f"{ts.name} has no column {c}")
                raise InputError("column", c, "present (required: <joint>.angle_rad and "
                                 "<joint>.<flexor|extensor|cylinder>.pressure_Pa for the run's actuation)", str(ts))
    has_fibers = not cyl
    if has_fibers:
        nmax = 1 if act == "single" else int(kw.get("fibers", dflt.fibers))
        for jn in JOINTS:
            for s in muscles:
                c = f"{jn}.{s}.active_fibers"
                if c not in cols:
                    raise InputError("column", c, "present for a muscle run (bundle or single)", str(ts))
                top = float(cols[c].max())
                if top > nmax + 1e-9:
                    raise InputError("config.fibers" if act == "bundle" else "config.actuation",
                                     kw.get("fibers") if act == "bundle" else act,
                                     f"a value consistent with {c} (max {top:g} active fibers)", rj)
    has_flow = all(f"{jn}.{s}.flow_m3_s" in cols for jn in JOINTS for s in muscles)
    has_power = all(f"{jn}.supply_power_W" in cols for jn in JOINTS)
    if not (has_flow or has_power):
        raise InputError("column", f"{JOINTS[0]}.supply_power_W",
                         "per-joint <joint>.supply_power_W or every <joint>.<muscle>.flow_m3_s", str(ts))
    has_force = all(f"foot_{s}.normal_force_N" in cols for s in "rl")
    if not has_force:
        notices.append("no foot_<s>.normal_force_N columns: stance and swing are taken from the gait's phase")
    # duration vs the time series
    t_end = float(t[-1] + dt)
    summ = None
    sp = folder / "summary.json"
    if sp.is_file():
        from mckibben_biped.tools.io.files import read_json
        try:
            summ = read_json(sp, "summary.json")
        except InputError:
            notices.append("summary.json is not valid UTF-8 JSON: ignored")
    fell = bool(summ.get("fell")) if isinstance(summ, dict) else False
    if "duration_s" in kw:
        d = kw["duration_s"]
        if t_end > d + 2 * dt or (t_end < d - 2 * dt and not fell):
            raise InputError("config.duration_s", d, f"the time series' length, {t_end:g} s "
                             "(shorter only for a run that fell, per summary.json)", rj)
    kw["duration_s"] = t_end
    kw.update(_replay_inputs(record, conf, folder, rj, notices))
    try:
        cfg = RunConfig(**kw).validate()
    except InputError as e:
        raise InputError(f"config.{_cfg_field(e.field)}", e.value, e.accepted, rj) from None
    # the gait and its period
    import mckibben_biped.gaits as gaits
    try:
        cycle = gaits.load_gait(cfg.gait, **cfg.gait_options())
    except InputError as e:
        raise InputError("config.gait", cfg.gait, e.accepted, rj, e.args[0]) from None
    s = cfg.speed_scale if cfg.speed_scale is not None else float(cycle.meta.get("default_speed_scale", 1.0))
    g = record.get("gait") if isinstance(record.get("gait"), dict) else {}
    per = g.get("period_s")
    if per is None:
        per = cycle.period_s
        notices.append("run.json has no gait.period_s: the gait's own period is used")
    if isinstance(per, bool) or not isinstance(per, (int, float)) or not (per > 0):
        raise InputError("gait.period_s", per, "a duration > 0 s", rj)
    period = float(per) / s
    t_fall = None
    if fell:
        tf = summ.get("fall_time_s")
        t_fall = float(tf) if isinstance(tf, (int, float)) and not isinstance(tf, bool) and math.isfinite(tf) \
            else t_end
        t_fall = min(t_fall, t_end)
    log = RobotLog(folder, ts, record, cols, cfg, period, dt, muscles, has_flow, has_power, has_fibers,
                   has_force, notices, summ if isinstance(summ, dict) else None, t_fall)
    if fell:
        notices.append(f"the run fell at {t_fall:.2f} s: analysed up to {FALL_MARGIN_S:g} s before the fall, "
                       f"{log.usable_cycles} whole gait cycle(s)")
        if log.usable_cycles < 1:
            raise InputError("summary.json fall_time_s", t_fall, f">= one whole gait cycle ({period:.2f} s) before "
                             f"the last {FALL_MARGIN_S:g} s before the fall", str(sp),
                             "the run fell too early to analyse")
    elif t_end < MIN_CYCLES * period:
        raise InputError("config.duration_s", t_end, f">= {MIN_CYCLES} gait cycles ({MIN_CYCLES * period:.2f} s) "
                         "for a train / held-out split", rj)
    return log


def _check_signs(cols: dict, src: str):
    """Gauge pressures and foot normal forces are >= 0 (noise gives small negatives): a column
    that is mostly negative was logged with the wrong sign and would read as a model gap. A
    cylinder's pressure is the difference across its piston (actuators/cylinder.py): signed."""
    for k, v in cols.items():
        if (k.endswith(".pressure_Pa") and not k.endswith(".cylinder.pressure_Pa")) or k.endswith(".normal_force_N"):
            scale = float(np.max(np.abs(v))) if v.size else 0.0
            big = np.abs(v) > 0.05 * scale   # above the noise: the signal's sign shows
            if big.sum() >= 10 and np.mean(v[big] < 0) > 0.5:
                raise InputError(f"column {k}", f"{np.mean(v[big] < 0):.0%} of the loaded samples < 0",
                                 "mostly >= 0", src, "the signal looks negated")


def _replay_inputs(record: dict, conf: dict, folder: Path, rj: str, notices: list) -> dict:
    """The gait (and its GRF file) to replay: the files run.json names relative to the run
    folder, verified by their content hashes (tools/run_io.resolve_input); never a path
    resolved against the current folder."""
    from mckibben_biped.tools.io.run_dir import GAIT_FILE_SUFFIXES, resolve_input
    out = {}
    gait = conf.get("gait")
    if not isinstance(gait, str):
        raise InputError("config.gait", gait, "a gait name or file", rj)
    p = resolve_input(record, "gait", folder, rj)
    if p is not None:
        out["gait"] = str(p)
        g = resolve_input(record, "grf", folder, rj)
        out["grf"] = str(g) if g is not None else None
    elif Path(gait).suffix.lower() in GAIT_FILE_SUFFIXES:
        gp = Path(gait)
        if not gp.is_absolute():
            gp = folder / gp
        if not gp.is_file():
            raise InputError("config.gait", gait, "a gait file recorded in run.json's inputs, or a path "
                             "relative to the run folder", rj, f"{gp} not found")
        notices.append(f"run.json records no content hash for its gait: {gp} is replayed unverified")
        out["gait"] = str(gp)
    return out


def _cfg_field(f: str) -> str:
    return {"--actuation": "actuation", "--fibers": "fibers", "--duration": "duration_s",
            "--speed-scale": "speed_scale"}.get(f, f.lstrip("-"))


# ----------------------------------------------------------------------------- signals

def supply_power(cols: dict, jn: str, muscles, supply_Pa: float) -> np.ndarray:
    """A joint's supply power: its logged column, else p_supply times the inflow of its muscles."""
    c = f"{jn}.supply_power_W"
    if c in cols:
        return cols[c]
    return supply_Pa * sum(np.maximum(cols[f"{jn}.{s}.flow_m3_s"], 0.0) for s in muscles)


@dataclass(frozen=True)
class Channel:
    name: str      # the column
    joint: str | None
    kind: str      # angle | pressure | flow | power | fibers | force


def channels(log: RobotLog) -> list:
    out = []
    for jn in JOINTS:
        out.append(Channel(f"{jn}.angle_rad", jn, "angle"))
        for s in log.muscles:
            out.append(Channel(f"{jn}.{s}.pressure_Pa", jn, "pressure"))
            if log.has_flow:
                out.append(Channel(f"{jn}.{s}.flow_m3_s", jn, "flow"))
            if log.has_fibers:
                out.append(Channel(f"{jn}.{s}.active_fibers", jn, "fibers"))
        out.append(Channel(f"{jn}.supply_power_W", jn, "power"))
    if log.has_force:
        for s in "rl":
            out.append(Channel(f"foot_{s}.normal_force_N", None, "force"))
    return out


def channel_values(cols: dict, ch: Channel, log: RobotLog) -> np.ndarray:
    if ch.kind == "power":
        return supply_power(cols, ch.joint, log.muscles, log.supply_Pa)
    return cols[ch.name]


def binned(cols: dict, chans: list, log: RobotLog, n_cycles: int) -> tuple:
    """(n_cycles, N_BINS, n_channels) bin means and (n_cycles, N_BINS) sample counts."""
    t = cols["time_s"]
    k = np.floor(t / log.period_s * N_BINS + 1e-9).astype(int)
    keep = k < n_cycles * N_BINS
    k = k[keep]
    cnt = np.bincount(k, minlength=n_cycles * N_BINS)[: n_cycles * N_BINS]
    out = np.zeros((n_cycles * N_BINS, len(chans)))
    for i, ch in enumerate(chans):
        v = channel_values(cols, ch, log)[: t.size][keep]
        out[:, i] = np.bincount(k, v, minlength=n_cycles * N_BINS)[: n_cycles * N_BINS] / np.maximum(cnt, 1)
    return out.reshape(n_cycles, N_BINS, len(chans)), cnt.reshape(n_cycles, N_BINS)


def noise_sigma(x: np.ndarray, window: int = 21) -> float:
    """White-noise sigma of one signal: robust spread of its high-frequency residual.

    The residual is the signal minus a local cubic (Savitzky-Golay, `window` samples); its
    MAD is robust to the valve steps of a pressure signal. Divided by sqrt(1 - h0), h0 the
    filter's centre weight, so that pure white noise gives its own sigma back.
    """
    from scipy.signal import savgol_coeffs, savgol_filter
    if x.size < 3 * window:
        return 0.0
    r = x - savgol_filter(x, window, 3, mode="interp")
    h0 = float(savgol_coeffs(window, 3)[window // 2])
    mad = float(np.median(np.abs(r - np.median(r))))
    return 1.4826 * mad / math.sqrt(1.0 - h0)
