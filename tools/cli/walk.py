"""`mckibben walk`: one headless gait run; prints its summary, writes a run folder, a rerun
recording or a video."""
from __future__ import annotations

from mckibben_biped.robot.run import SCHEMES
from mckibben_biped.tools import walking
from mckibben_biped.tools.cli.run_options import add_run_options, config_from_args


def register(sub):
    w = sub.add_parser("walk", help="one headless gait run; writes a run folder")
    add_run_options(w)
    w.add_argument("--actuation", default="bundle", choices=SCHEMES)
    w.add_argument("--out", default=None, help="run folder: run.json, timeseries.parquet, summary.json")
    w.add_argument("--rerun", default=None, metavar="FILE.rrd", help="write a rerun recording")
    w.add_argument("--video", default=None, metavar="FILE.mp4",
                   help="render an MP4 offscreen from the run's logged poses (tracking camera)")
    w.add_argument("--fps", type=float, default=25.0, help="video frames per second (default 25)")
    w.set_defaults(func=run_walk)


def run_walk(args) -> int:
    from mckibben_biped.tools.io.outputs import claim_outputs
    with claim_outputs(args.force, folders={"--out": args.out}, files={"--rerun": args.rerun}):
        return _walk(args)


def _walk(args) -> int:
    from mckibben_biped.robot import results
    from mckibben_biped.tools.io import run_dir as run_io
    cfg = config_from_args(args, args.actuation)
    if args.video:
        from mckibben_biped.tools.recording import video
        if not str(args.video).lower().endswith(".mp4"):
            from mckibben_biped.actuators.errors import InputError
            raise InputError("--video", args.video, "a file name ending in .mp4")
        video.check_backend()   # before the run: no GL backend is one line, not a lost simulation
        if not (video.FPS_RANGE[0] <= args.fps <= video.FPS_RANGE[1]):
            from mckibben_biped.actuators.errors import InputError
            raise InputError("--fps", args.fps, f"[{video.FPS_RANGE[0]:g}, {video.FPS_RANGE[1]:g}] frames per second")
    if args.rerun:
        from mckibben_biped.tools.recording import rrd as recording
        res = recording.walk_recorded(cfg, args.rerun, progress=True, release_streams=True)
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
        from mckibben_biped.tools.recording import video
        print(f"wrote {video.write_video(res, args.video, fps=args.fps)}")
    return 0
