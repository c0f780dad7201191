"""Walk the robot on bundles, read its log by name, compare the three schemes, save the files.

Run: python examples/walk_and_compare.py [OUT_DIR]   (about 10 s; OUT_DIR defaults to ./example_out)
"""
import sys
from pathlib import Path

import numpy as np

from mckibben_biped import RunConfig, compare, walk
from mckibben_biped.actuators.units import psi_to_Pa


def main(out_dir: str = "example_out") -> int:
    out = Path(out_dir)

    # One walk: the default gait (0.8 m/s) on 4-fiber bundles at 300 psi, long enough for 10 m.
    res = walk(RunConfig(gait="walk", actuation="bundle", fibers=4, supply_Pa=psi_to_Pa(300.0)))
    s = res.summary
    print(f"bundle: {s['distance_m']:.2f} m in {s['duration_s']:.1f} s, supply {s['supply_J']:.0f} J, "
          f"COT {s['cot']:.2f}, ledger closure {s['ledger_closure_rel']:.1e}, fell={s['fell']}")

    # Series by name (docs/formats.md): SI units, one value per 1 ms physics step.
    t = res.time
    knee = res.series("knee_r.angle_rad")
    p = res.series("knee_r.extensor.pressure_Pa")
    fibers = res.series("knee_r.extensor.active_fibers")
    stance = res.series("foot_r.normal_force_N") > 1.0
    print(f"knee_r: {np.degrees(knee.min()):.0f}..{np.degrees(knee.max()):.0f} deg; extensor pressure up to "
          f"{p.max() / 6894.757:.0f} psi, {fibers.mean():.2f} fibers on average; right foot on the ground "
          f"{100 * stance.mean():.0f} % of {t[-1]:.1f} s")

    # Where the energy goes, per joint (J). Throttling counts meter-in and meter-out losses; the
    # meter-out part is paid by the load pushing oil back, so it can exceed the joint's supply.
    for joint, pj in s["per_joint"].items():
        print(f"  {joint:8s} supply {pj['supply_J']:6.0f} J  throttling {pj['throttling_J']:6.0f} J  "
              f"positive work {pj['mechanical_positive_J']:5.0f} J")

    # The three schemes on the same gait.
    cmp = compare(RunConfig(gait="walk"))
    for scheme, r in cmp.summary["schemes"].items():
        print(f"{scheme:9s} supply {r['supply_J']:7.0f} J   COT {r['cot']:.2f}")
    print(f"bundle saves {cmp.summary['bundle_saving_vs_cylinder_pct']:.0f} % of the cylinders' supply energy")

    # The same files the command line writes: run folder, and a rerun recording.
    res.save(out / "bundle_run")
    res.save_rerun(out / "bundle.rrd")
    print(f"wrote {out / 'bundle_run'} and {out / 'bundle.rrd'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
