"""`mckibben mjcf --native OUT.xml`: the robot on native MuJoCo actuators, for viewers, MJX, dm_control."""
from __future__ import annotations

from mckibben_biped.robot.run import DEFAULT_SUPPLY_PSI


def register(sub):
    p = sub.add_parser("mjcf", help="write the robot as a stand-alone MJCF on native actuators (no callbacks)")
    p.add_argument("--native", required=True, metavar="OUT.xml", help="the MJCF to write")
    p.add_argument("--model", default=None, help="the source MJCF (default: the built-in robot)")
    p.add_argument("--supply-psi", type=float, default=DEFAULT_SUPPLY_PSI,
                   help="supply the muscles' pressure range and gain fit use (default 300 psi)")
    p.add_argument("--gait", default="walk", help="gait whose first pose is the keyframe (default walk)")
    p.set_defaults(func=run)


def run(args) -> int:
    from mckibben_biped.actuators.errors import InputError
    from mckibben_biped.robot import native_model

    if not (10.0 <= args.supply_psi <= 400.0):
        raise InputError("--supply-psi", args.supply_psi, "[10, 400] psi (the fibers' rating is 400 psi)")
    fits = native_model.write_native_mjcf(args.native, args.model, args.supply_psi, args.gait)
    worst = max(fits.values(), key=lambda f: f["max_rel"])
    print(f"wrote {args.native}: muscles as native pressure actuators (gain affine in length; fit error "
          f"RMS <= {max(f['rms_rel'] for f in fits.values()):.1%}, max {worst['max_rel']:.1%} of peak tension), "
          f"cylinders as PD servos, keyframe '{native_model.KEY_NAME}' standing")
    return 0
