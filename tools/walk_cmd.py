"""`mckibben walk` and `mckibben compare`: headless gait runs and the COT comparison."""
from __future__ import annotations

import sys
from pathlib import Path

from mckibben_biped.actuators.units import Pa_to_psi, litre_to_m3, lpm_to_m3_s, m3_s_to_lpm, m3_to_litre, psi_to_Pa
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.robot.run import DEFAULT_SUPPLY_PSI, SCHEMES, RunConfig
from mckibben_biped.tools import walking
from mckibben_biped.tools.fileio import write_json


def _common(p):
    p.add_argument("--gait", default="walk", help="walk | walk-slow | walk-fast | opensim | FILE.csv/.mot/.sto")
    p.add_argument("--fibers", type=int, default=4, help="fibers per bundle (default 4)")
    p.add_argument("--supply-psi", type=float, default=DEFAULT_SUPPLY_PSI, help="supply pressure (default 300 psi)")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: long enough for 10 m)")
    p.add_argument("--speed-scale", type=float, default=None, help="playback speed factor (default: the gait's)")
    p.add_argument("--hysteresis-band", type=float, default=RunConfig.hysteresis_band,
                   help=f"recruitment hysteresis (default {RunConfig.hysteresis_band})")
    p.add_argument("--tank-psi", type=float, default=Pa_to_psi(RunConfig.tank_Pa),
                   help=f"return-line pressure; 0 vents idle fibers, which then go slack and pay their fill "
                        f"(default {Pa_to_psi(RunConfig.tank_Pa):.0f} psi, a charged return)")
    p.add_argument("--switch-time", type=float, default=RunConfig.switch_time_s,
                   help=f"on/off fiber valve switching time, s (default {RunConfig.switch_time_s})")
    p.add_argument("--min-dwell", type=float, default=RunConfig.min_dwell_s,
                   help=f"least time a recruitment command is held, s (default {RunConfig.min_dwell_s})")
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
                   help=f"--supply pump: pump flow, L/min (default {m3_s_to_lpm(RunConfig.pump_flow_m3_s):g})")
    p.add_argument("--accumulator-l", type=float, default=m3_to_litre(RunConfig.accumulator_m3),
                   help=f"--supply pump: accumulator gas volume at precharge, L "
                        f"(default {m3_to_litre(RunConfig.accumulator_m3):g})")
    p.add_argument("--reference-callbacks", action="store_true",
                   help="use the plain-Python callbacks instead of the compiled ones (slow; for checking)")


def _cfg(args, actuation) -> RunConfig:
    return RunConfig(gait=args.gait, actuation=actuation, fibers=args.fibers, supply_psi=args.supply_psi,
                     duration_s=args.duration, speed_scale=args.speed_scale, hysteresis_band=args.hysteresis_band,
                     tank_Pa=psi_to_Pa(args.tank_psi), switch_time_s=args.switch_time, min_dwell_s=args.min_dwell,
                     model=args.model, compiled=not args.reference_callbacks, boom_pitch=args.boom_pitch,
                     speed_m_s=args.speed, step_length_m=args.step_length, pelvis_tilt=args.pelvis_tilt,
                     thigh_m=args.thigh_m, shank_m=args.shank_m, grf=args.grf, supply_kind=args.supply,
                     pump_flow_m3_s=lpm_to_m3_s(args.pump_lpm), accumulator_m3=litre_to_m3(args.accumulator_l))


def register(sub):
    w = sub.add_parser("walk", help="one headless gait run; writes a run folder")
    _common(w)
    w.add_argument("--actuation", default="bundle", choices=SCHEMES)
    w.add_argument("--out", default=None, help="run folder: run.json, timeseries.parquet, summary.json")
    w.add_argument("--rerun", default=None, metavar="FILE.rrd", help="write a rerun recording")
    w.add_argument("--video", default=None, metavar="FILE.mp4",
                   help="render an MP4 offscreen from the run's logged poses (tracking camera)")
    w.add_argument("--fps", type=float, default=25.0, help="video frames per second (default 25)")
    w.set_defaults(func=run_walk)
    c = sub.add_parser("compare", help="two cylinder circuits vs single muscle vs bundle on one gait: COT table")
    _common(c)
    c.add_argument("--json", default=None, help="write the comparison as JSON")
    c.add_argument("--plots", default=None, metavar="PREFIX", help="PREFIX_energy.png, PREFIX_joint_power.png")
    c.add_argument("--out", default=None, help="folder: one run folder per scheme")
    c.add_argument("--rerun", default=None, metavar="DIR", help="one rerun recording per scheme")
    c.set_defaults(func=run_compare)
    v = sub.add_parser("cot-speed", help="cost of transport against speed, every scheme, generated gaits")
    _common(v)
    v.add_argument("--speeds", default="0.5,0.8,1.0,1.25,1.5", help="m/s, comma-separated")
    v.add_argument("--json", default=None, help="write the rows as JSON")
    v.add_argument("--plot", default=None, metavar="FILE.png", help="COT against speed")
    v.set_defaults(func=run_cot_speed)


def _record(res, path):
    from mckibben_biped.tools import recording
    recording.write_rrd(res, path)
    print(f"wrote {path}")


def run_walk(args) -> int:
    from mckibben_biped.tools.outputs import claim_outputs
    with claim_outputs(args.force, folders={"--out": args.out}, files={"--rerun": args.rerun}):
        return _walk(args)


def _walk(args) -> int:
    from mckibben_biped.robot import results
    from mckibben_biped.tools import run_io
    cfg = _cfg(args, args.actuation)
    if args.video:
        from mckibben_biped.tools import video
        if not str(args.video).lower().endswith(".mp4"):
            from mckibben_biped.actuators.errors import InputError
            raise InputError("--video", args.video, "a file name ending in .mp4")
        video.check_backend()   # before the run: no GL backend is one line, not a lost simulation
        if not (video.FPS_RANGE[0] <= args.fps <= video.FPS_RANGE[1]):
            from mckibben_biped.actuators.errors import InputError
            raise InputError("--fps", args.fps, f"[{video.FPS_RANGE[0]:g}, {video.FPS_RANGE[1]:g}] frames per second")
    if args.rerun:
        from mckibben_biped.tools import recording
        res = recording.walk_recorded(cfg, args.rerun, progress=True)
    else:
        res = walking.walk(cfg, progress=True)
    s = results.summary(res)
    print(f"{args.actuation}: {s['distance_m']:.2f} m in {s['duration_s']:.1f} s, fell={s['fell']}, "
          f"supply {s['supply_J']:.0f} J, COT {walking.fmt_cot(s)}, closure {s['ledger_closure_rel']:.1e}, "
          f"mechanical closure {s['mechanical_closure_rel']:.1e}, real-time x{s['realtime_factor']:.0f}")
    print("losses J: " + ", ".join(f"{k} {s[k + '_J']:.0f}" for k in results.LOSS_TERMS)
          + f"; recruitment {s['recruitment_switches_per_s']:.1f} switches/s per muscle")
    print(walking.validity_line(s))
    if args.out:
        print(f"wrote {run_io.write_run(res, args.out)}")
    if args.rerun:
        print(f"wrote {args.rerun}")
    if args.video:
        from mckibben_biped.tools import video
        print(f"wrote {video.write_video(res, args.video, fps=args.fps)}")
    return 0


def run_compare(args) -> int:
    from mckibben_biped.tools.outputs import claim_outputs
    plots = [f"{args.plots}_energy.png", f"{args.plots}_joint_power.png"] if args.plots else None
    with claim_outputs(args.force, folders={"--out": args.out, "--rerun": args.rerun},
                       files={"--json": args.json, "--plots": plots}):
        return _compare(args)


def _compare(args) -> int:
    runs, out = walking.compare(_cfg(args, "bundle"), progress=True)
    for line in walking.table_lines(out):
        print(line)
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plots:
        for p in walking.plots(runs, out, args.plots):
            print(f"wrote {p}")
    if args.out:
        from mckibben_biped.tools import run_io
        for s, r in runs.items():
            run_io.write_run(r, Path(args.out) / s)
        print(f"wrote {args.out}/{{{','.join(runs)}}}")
    if args.rerun:
        for s, r in runs.items():
            _record(r, Path(args.rerun) / f"{s}.rrd")
    if out["invalid_runs"]:
        print("warning: invalid runs (no saving against them): " + "; ".join(
            f"{k}: {', '.join(v)}" for k, v in out["invalid_runs"].items()), file=sys.stderr)
    return 0


def run_cot_speed(args) -> int:
    from mckibben_biped.tools import cot_speed
    speeds = cot_speed.parse_speeds(args.speeds)
    if args.speed is not None:
        raise InputError("--speed", args.speed, "not with cot-speed (use --speeds)")
    rows = cot_speed.cot_against_speed(_cfg(args, "bundle"), speeds, progress=True)
    for line in cot_speed.table_lines(rows):
        print(line)
    if args.json:
        write_json(args.json, {"gait": args.gait, "boom_pitch": args.boom_pitch, "rows": rows})
        print(f"wrote {args.json}")
    if args.plot:
        print(f"wrote {cot_speed.plot(rows, args.plot)}")
    return 0
