"""`mckibben mjcf --native OUT.xml`: the robot on native MuJoCo actuators, for viewers, MJX, dm_control."""
from __future__ import annotations

from mckibben_biped.actuators.params import check_value, range_text
from mckibben_biped.actuators.units import Pa_to_psi, psi_to_Pa
from mckibben_biped.robot.run import RunConfig


def register(sub):
    p = sub.add_parser("mjcf", help="write the robot as a stand-alone MJCF on native actuators (no callbacks)")
    p.add_argument("--native", required=True, metavar="OUT.xml", help="the MJCF to write")
    p.add_argument("--model", default=None, help="the source MJCF (default: the built-in robot)")
    p.add_argument("--supply-psi", type=float, default=Pa_to_psi(RunConfig.supply_Pa),
                   help=f"supply the muscles' pressure range and gain fit use, "
                        f"{range_text(RunConfig, 'supply_Pa', Pa_to_psi, 'psi')} "
                        f"(default {Pa_to_psi(RunConfig.supply_Pa):.0f} psi)")
    p.add_argument("--gait", default="walk", help="gait whose first pose is the keyframe (default walk)")
    p.set_defaults(func=run)


def run(args) -> int:
    from mckibben_biped.robot import native_model
    from mckibben_biped.tools.io.files import write_text
    from mckibben_biped.tools.io.outputs import claim_outputs

    supply = check_value(RunConfig, "supply_Pa", psi_to_Pa(args.supply_psi), "--supply-psi", Pa_to_psi, "psi")
    with claim_outputs(args.force, files={"--native": args.native}):
        xml, fits = native_model.native_mjcf_xml(args.model, supply, args.gait)
        write_text(args.native, xml)
    worst = max(fits.values(), key=lambda f: f["max_rel"])
    print(f"wrote {args.native}: muscles as native pressure actuators (gain affine in length; fit error "
          f"RMS <= {max(f['rms_rel'] for f in fits.values()):.1%}, max {worst['max_rel']:.1%} of peak tension), "
          f"cylinders as PD servos, keyframe '{native_model.KEY_NAME}' standing")
    return 0
