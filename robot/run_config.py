"""What one run is: the actuation schemes and `RunConfig`, everything a run needs and
`run.json` stores so that the run can be replayed (robot/run.py runs it).

The config holds SI values; each circuit parameter's default and range come from the
component record that declares it (actuators/), which `RunConfig.bundle()`, `supply()`,
`line()` and `pump()` build for the run.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mckibben_biped.actuators.bundle import BundleParams, check_bundle
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.params import check, check_value, param_from
from mckibben_biped.actuators import supply as SUP
from mckibben_biped.actuators.units import psi_to_Pa
from mckibben_biped.actuators.valve import LineParams, SupplyParams, ValveParams
from mckibben_biped.robot.model import DESIGN_SUPPLY_PA

SCHEMES = ("cylinder", "cylinder_independent", "single", "bundle")
CYLINDER_SCHEMES = ("cylinder", "cylinder_independent")
BOOM_PITCH = ("free", "locked")   # free: the robot carries its torso (robot/balance.py)
SUPPLY_KINDS = ("ideal", "pump")


def is_cylinder(actuation: str) -> bool:
    """Both cylinder baselines drive the same piston actuators; only their valve circuit differs."""
    return actuation in CYLINDER_SCHEMES


@dataclass(frozen=True)
class RunConfig:
    """Everything one run needs; `run.json` stores it so that the run can be replayed.

    Parameters
    ----------
    gait : str
        ``"walk"`` (0.8 m/s), ``"walk-slow"``, ``"walk-fast"``, ``"opensim"``, or a path to a
        CSV / .mot / .sto gait file.
    actuation : str
        ``"bundle"`` (variable recruitment), ``"single"`` (one equivalent muscle per side) or
        ``"cylinder"`` (throttled double-acting cylinder).
    fibers : int
        Fibers per bundle (``single`` uses 1; ``cylinder`` ignores it); default and range are
        actuators/bundle.BundleParams.n_fibers'.
    supply_Pa : float
        Supply pressure, Pa gauge: actuators/valve.SupplyParams.supply_Pa, from 10 psi up to
        the fibers' rating (actuators/fiber.FiberParams.rating_Pa, 400 psi); default the
        supply the robot is sized for (robot/model.DESIGN_SUPPLY_PA, 300 psi). The CLI takes
        psi and converts at the edge.
    duration_s : float or None
        Simulated time, s, in (0, 600]; None: long enough to cover 10 m.
    speed_scale : float or None
        Playback speed factor of the gait, 0.25 to 4; None: the gait's own default.
    hysteresis_band : float
        De-recruit only when the lower level has this fraction of capacity to spare, [0, 0.9).
    valve_tau_s : float
        Time constant of the pressure's first-order lag behind its command (valve + line), s.
    model : str or None
        An MJCF replacing the built-in robot (same joint, tendon and actuator names).
    compiled : bool
        Compiled callbacks (True) or the plain-Python reference callbacks (slow; for checking).
    supply_droop_Pa_s_m3, line_compliance_m3_Pa, joint_backlash_rad
        Effects for making "real" data for the diagnosis: supply pressure droop per unit
        flow (Pa s/m^3), line compliance per muscle (m^3/Pa), play before each joint's
        encoder (rad, six values in JOINTS order). 0 is the nominal, ideal hydraulics.
    """

    gait: str = "walk"
    actuation: str = "bundle"
    fibers: int = BundleParams.n_fibers
    supply_Pa: float = param_from(SupplyParams, "supply_Pa", default=DESIGN_SUPPLY_PA, lo=psi_to_Pa(10.0),
                                  hi=FiberParams.rating_Pa)
    duration_s: float | None = None    # None: long enough for 10 m (tools/walking.py)
    speed_scale: float | None = None   # None: the gait's own default (1.0 for most)
    hysteresis_band: float = BundleParams.hysteresis_band
    valve_tau_s: float = ValveParams.tau_s
    # The circuit (actuators/valve.py, actuators/bundle.py): return-line pressure, oil
    # stiffness, on/off fiber valve switching time and the least dwell of a command.
    tank_Pa: float = SupplyParams.tank_Pa
    bulk_modulus_Pa: float = LineParams.bulk_modulus_Pa
    switch_time_s: float = BundleParams.switch_time_s
    min_dwell_s: float = BundleParams.min_dwell_s
    demand_filter_s: float = BundleParams.demand_filter_s
    prompt_recruitment: int = BundleParams.prompt_recruitment   # 1: actuators/bundle_valves.recruit_command
    model: str | None = None
    grf: str | None = None             # an OpenSim gait's ground-reaction file (None: gaits.grf_name)
    compiled: bool = True
    # Effects for making "real" data (tools/diagnosis); 0 is the nominal, ideal hydraulics.
    supply_droop_Pa_s_m3: float = 0.0
    line_compliance_m3_Pa: float = 0.0
    joint_backlash_rad: tuple = (0.0,) * 6   # per joint (JOINTS order): play before its encoder
    boom_pitch: str = "free"   # free | locked: whether the boom also holds the torso's pitch
    # The supply: "ideal" (a constant-pressure source, the default) or "pump": a
    # pressure-compensated pump of pump_flow_m3_s and a gas accumulator of accumulator_m3 on
    # one node, whose pressure droops with demand (actuators/supply.py; RunConfig.pump).
    supply_kind: str = "ideal"
    pump_flow_m3_s: float = 1e-3
    accumulator_m3: float = 1e-3
    # Gait options (gaits.load_gait): speed and step of a generated gait (None: the preset's
    # speed, the step from it); a human trial's pelvis tilt and the subject's segments
    # (None: the trial's known subject, else gaits.retarget's defaults).
    speed_m_s: float | None = None
    step_length_m: float | None = None
    pelvis_tilt: str = "auto"
    thigh_m: float | None = None
    shank_m: float | None = None

    def gait_options(self) -> dict:
        """The keyword arguments of gaits.load_gait that this config sets."""
        kw = {"speed_m_s": self.speed_m_s, "step_length_m": self.step_length_m, "thigh_m": self.thigh_m,
              "shank_m": self.shank_m, "grf": self.grf}
        kw = {k: v for k, v in kw.items() if v is not None}
        if self.pelvis_tilt != "auto":
            kw["pelvis_tilt"] = self.pelvis_tilt
        return kw

    def validate(self):
        if self.actuation not in SCHEMES:
            raise InputError("--actuation", self.actuation, " | ".join(SCHEMES))
        if isinstance(self.fibers, bool) or int(self.fibers) != self.fibers:
            raise InputError("--fibers", self.fibers, "an integer")
        check_value(BundleParams, "n_fibers", int(self.fibers), "--fibers")
        check_value(RunConfig, "supply_Pa", float(self.supply_Pa), "supply_Pa")
        if self.duration_s is not None and not (0.0 < self.duration_s <= 600.0):
            raise InputError("--duration", self.duration_s, "(0, 600] s")
        if self.speed_scale is not None and not (0.25 <= self.speed_scale <= 4.0):
            raise InputError("--speed-scale", self.speed_scale, "[0.25, 4]")
        if not (0.0 <= self.supply_droop_Pa_s_m3 <= 1e12):
            raise InputError("supply_droop_Pa_s_m3", self.supply_droop_Pa_s_m3, "[0, 1e12] Pa s/m^3")
        if len(self.joint_backlash_rad) != 6 or not all(0.0 <= float(b) <= 0.2 for b in self.joint_backlash_rad):
            raise InputError("joint_backlash_rad", self.joint_backlash_rad, "6 values in [0, 0.2] rad")
        if not (0.0 <= self.line_compliance_m3_Pa <= 1e-9):
            raise InputError("line_compliance_m3_Pa", self.line_compliance_m3_Pa, "[0, 1e-9] m^3/Pa")
        if self.boom_pitch not in BOOM_PITCH:
            raise InputError("--boom-pitch", self.boom_pitch, " | ".join(BOOM_PITCH))
        if self.speed_m_s is not None and not (0.1 <= self.speed_m_s <= 3.0):
            raise InputError("--speed", self.speed_m_s, "[0.1, 3] m/s")
        if self.step_length_m is not None and not (0.05 <= self.step_length_m <= 1.0):
            raise InputError("--step-length", self.step_length_m, "[0.05, 1.0] m")
        if self.pelvis_tilt not in ("auto", "on", "off"):
            raise InputError("--pelvis-tilt", self.pelvis_tilt, "auto | on | off")
        for name, v in (("--thigh-m", self.thigh_m), ("--shank-m", self.shank_m)):
            if v is not None and not (0.2 <= v <= 0.7):
                raise InputError(name, v, "[0.2, 0.7] m (an adult's segment)")
        if self.supply_kind not in SUPPLY_KINDS:
            raise InputError("--supply", self.supply_kind, " | ".join(SUPPLY_KINDS))
        if self.supply_kind == "pump":
            if self.supply_droop_Pa_s_m3 != 0.0:
                raise InputError("supply_droop_Pa_s_m3", self.supply_droop_Pa_s_m3, "0 with the pump supply",
                                 "run config", "the pump node droops by itself")
            SUP.check_supply(self.pump(), "run config")
        check_bundle(self.bundle(), "run config")
        check(self.supply(), "run config")
        check(self.line(), "run config")
        check(ValveParams(tau_s=self.valve_tau_s), "run config")
        if self.tank_Pa >= self.supply_Pa:
            raise InputError("tank_Pa", self.tank_Pa, f"< the supply, {self.supply_Pa:g} Pa", "run config")
        return self

    # The component records this run's circuit is made of (each declared once, in SI).
    def bundle(self) -> BundleParams:
        return BundleParams(n_fibers=1 if self.actuation == "single" else int(self.fibers),
                            hysteresis_band=self.hysteresis_band, switch_time_s=self.switch_time_s,
                            min_dwell_s=self.min_dwell_s, demand_filter_s=self.demand_filter_s,
                            prompt_recruitment=int(self.prompt_recruitment))

    def supply(self) -> SupplyParams:
        return SupplyParams(supply_Pa=self.supply_Pa, tank_Pa=self.tank_Pa,
                            droop_Pa_s_m3=self.supply_droop_Pa_s_m3)

    def line(self) -> LineParams:
        return LineParams(bulk_modulus_Pa=self.bulk_modulus_Pa, compliance_m3_Pa=self.line_compliance_m3_Pa)

    def pump(self) -> SUP.PumpSupplyParams:
        """The robot's pump node at this run's supply pressure p_s: a pressure-compensated pump
        whose flow falls from full at 0.95 p_s to none at p_s (a 5 % compensator band), so the
        node idles at p_s and droops with demand; a safety relief at 1.1 p_s (5 % override);
        the accumulator precharged to 0.7 p_s; half a litre of oil in the lines."""
        ps = self.supply_Pa
        return SUP.PumpSupplyParams(pump_flow_m3_s=self.pump_flow_m3_s, compensator_Pa=0.95 * ps,
                                    compensator_band_Pa=0.05 * ps, relief_crack_Pa=1.1 * ps,
                                    relief_override_Pa=0.05 * ps, precharge_Pa=0.7 * ps,
                                    gas_volume_m3=self.accumulator_m3, line_volume_m3=5e-4)


def config_kwargs(record: dict) -> dict:
    """A run.json `config` object as RunConfig keyword arguments. Records written before the
    supply was held in Pa carry `supply_psi` (converted here) and `seed` (never read, dropped);
    keys RunConfig does not have are left out."""
    conf = dict(record)
    if "supply_psi" in conf and "supply_Pa" not in conf:
        v = conf.pop("supply_psi")
        conf["supply_Pa"] = psi_to_Pa(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    names = {f.name for f in dataclasses.fields(RunConfig)}
    return {k: v for k, v in conf.items() if k in names}

