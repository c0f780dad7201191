"""The run options `walk`, `compare` and `cot-speed` share, and the RunConfig they describe.

Defaults and ranges are the dataclass fields' (robot/run.RunConfig, actuators/bundle.BundleParams);
psi, L/min and L are converted to SI here, at the edge, and each value is checked here against
its field's range, the error naming the flag and stating value and range in the flag's unit.
"""
from __future__ import annotations

from mckibben_biped.actuators.bundle import BundleParams
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.params import check_value, range_text
from mckibben_biped.actuators.units import Pa_to_psi, litre_to_m3, lpm_to_m3_s, m3_s_to_lpm, m3_to_litre, psi_to_Pa
from mckibben_biped.actuators.supply import PumpSupplyParams
from mckibben_biped.actuators.valve import SupplyParams
from mckibben_biped.robot.run import RunConfig


def add_run_options(p):
    """The options every walking command takes: gait, circuit, model, gait options."""
    p.add_argument("--gait", default="walk", help="walk | walk-slow | walk-fast | opensim | FILE.csv/.mot/.sto")
    p.add_argument("--fibers", type=int, default=RunConfig.fibers,
                   help=f"fibers per bundle, {range_text(BundleParams, 'n_fibers')} (default %(default)s)")
    p.add_argument("--supply-psi", type=float, default=Pa_to_psi(RunConfig.supply_Pa),
                   help=f"supply pressure, {range_text(RunConfig, 'supply_Pa', Pa_to_psi, 'psi')} and above "
                        f"--tank-psi (default {Pa_to_psi(RunConfig.supply_Pa):.0f} psi)")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: long enough for 10 m)")
    p.add_argument("--speed-scale", type=float, default=None, help="playback speed factor (default: the gait's)")
    p.add_argument("--hysteresis-band", type=float, default=RunConfig.hysteresis_band,
                   help=f"recruitment hysteresis (default {RunConfig.hysteresis_band})")
    p.add_argument("--tank-psi", type=float, default=Pa_to_psi(RunConfig.tank_Pa),
                   help=f"return-line pressure, {range_text(SupplyParams, 'tank_Pa', Pa_to_psi, 'psi')} and below "
                        f"--supply-psi; 0 vents idle fibers, which then go slack and pay their fill "
                        f"(default {Pa_to_psi(RunConfig.tank_Pa):.0f} psi, a charged return)")
    p.add_argument("--switch-time", type=float, default=RunConfig.switch_time_s,
                   help=f"on/off fiber valve switching time, s (default {RunConfig.switch_time_s})")
    p.add_argument("--min-dwell", type=float, default=RunConfig.min_dwell_s,
                   help=f"least time a recruitment command is held, s (default {RunConfig.min_dwell_s})")
    p.add_argument("--recruitment", default="standard" if not RunConfig.prompt_recruitment else "prompt",
                   choices=("standard", "prompt"),
                   help="bundle recruitment: prompt (a dwell per on/off valve, decided on the demand's "
                        "envelope: delivers the torque asked for and walks 1.5 m/s, keeps more fibers in) or "
                        "standard (one dwell for the whole bundle, decided on the filtered demand: lags a "
                        f"rising demand); default {'prompt' if RunConfig.prompt_recruitment else 'standard'}; "
                        "README, Recruitment")
    p.add_argument("--model", default=None, help="an MJCF replacing the built-in robot")
    p.add_argument("--boom-pitch", default="free", choices=("free", "locked"),
                   help="free: the robot carries its torso (default); locked: the boom holds its pitch "
                        "(its moment is reported)")
    p.add_argument("--speed", type=float, default=None, metavar="M_S",
                   help="speed of a generated gait (walk, walk-slow, walk-fast), m/s (default: the preset's)")
    p.add_argument("--step-length", type=float, default=None, metavar="M",
                   help="step of a generated gait, m (default: from the speed, as in human walking)")
    p.add_argument("--pelvis-tilt", default="auto", choices=("auto", "on", "off"),
                   help="human trials: add pelvis_tilt to the hips (auto: when the file has it)")
    p.add_argument("--thigh-m", type=float, default=None, help="human trials: the subject's thigh (default 0.455 m)")
    p.add_argument("--shank-m", type=float, default=None, help="human trials: the subject's shank (default 0.425 m)")
    p.add_argument("--grf", default=None, metavar="FILE.mot",
                   help="ground reactions of an OpenSim gait (default: exactly NAME_grf.mot beside NAME_IK.mot)")
    p.add_argument("--supply", default="ideal", choices=("ideal", "pump"),
                   help="ideal: a constant-pressure source (default); pump: a pressure-compensated pump "
                        "and an accumulator whose pressure droops with demand (summary: pump)")
    p.add_argument("--pump-lpm", type=float, default=m3_s_to_lpm(RunConfig.pump_flow_m3_s),
                   help=f"--supply pump: pump flow, "
                        f"{range_text(PumpSupplyParams, 'pump_flow_m3_s', m3_s_to_lpm, 'L/min')} "
                        f"(default {m3_s_to_lpm(RunConfig.pump_flow_m3_s):g})")
    p.add_argument("--accumulator-l", type=float, default=m3_to_litre(RunConfig.accumulator_m3),
                   help=f"--supply pump: accumulator gas volume at precharge, "
                        f"{range_text(PumpSupplyParams, 'gas_volume_m3', m3_to_litre, 'L')} "
                        f"(default {m3_to_litre(RunConfig.accumulator_m3):g})")
    p.add_argument("--reference-callbacks", action="store_true",
                   help="use the plain-Python callbacks instead of the compiled ones (slow; for checking)")


def supply_Pa(args) -> float:
    """--supply-psi in Pa, checked against RunConfig.supply_Pa's range (stated in psi)."""
    return check_value(RunConfig, "supply_Pa", psi_to_Pa(args.supply_psi), "--supply-psi", Pa_to_psi, "psi")


def tank_Pa(args, supply: float) -> float:
    """--tank-psi in Pa, in SupplyParams.tank_Pa's range and below the supply (both stated in psi)."""
    tank = check_value(SupplyParams, "tank_Pa", psi_to_Pa(args.tank_psi), "--tank-psi", Pa_to_psi, "psi")
    if tank >= supply:
        hint = "the return line sits below the supply: lower --tank-psi or raise --supply-psi"
        if args.tank_psi == Pa_to_psi(RunConfig.tank_Pa):   # the default tank: the supply given is too low
            raise InputError("--supply-psi", args.supply_psi, f"above --tank-psi, {args.tank_psi:g} psi", hint=hint)
        raise InputError("--tank-psi", args.tank_psi, f"below --supply-psi, {args.supply_psi:g} psi", hint=hint)
    return tank


def pump_flow_m3_s(args) -> float:
    return check_value(PumpSupplyParams, "pump_flow_m3_s", lpm_to_m3_s(args.pump_lpm), "--pump-lpm",
                       m3_s_to_lpm, "L/min")


def accumulator_m3(args) -> float:
    return check_value(PumpSupplyParams, "gas_volume_m3", litre_to_m3(args.accumulator_l), "--accumulator-l",
                       m3_to_litre, "L")


def config_from_args(args, actuation: str) -> RunConfig:
    """The RunConfig the options describe, converted to SI and checked here, at the edge."""
    supply = supply_Pa(args)
    return RunConfig(gait=args.gait, actuation=actuation, fibers=args.fibers, supply_Pa=supply,
                     duration_s=args.duration, speed_scale=args.speed_scale, hysteresis_band=args.hysteresis_band,
                     tank_Pa=tank_Pa(args, supply), switch_time_s=args.switch_time, min_dwell_s=args.min_dwell,
                     prompt_recruitment=int(args.recruitment == "prompt"),
                     model=args.model, compiled=not args.reference_callbacks, boom_pitch=args.boom_pitch,
                     speed_m_s=args.speed, step_length_m=args.step_length, pelvis_tilt=args.pelvis_tilt,
                     thigh_m=args.thigh_m, shank_m=args.shank_m, grf=args.grf, supply_kind=args.supply,
                     pump_flow_m3_s=pump_flow_m3_s(args), accumulator_m3=accumulator_m3(args))
