"""`energetics`: transduction efficiency of isobaric contraction cycles (paper Figs. 1 and 3).

Registered by tools/cli/main.py as `module.register(subparsers)`; `run(args)` returns the
exit status (2 on bad input, printed in one line). The physics lives in
`actuators/energetics.py`, `actuators/bladder.py` and `actuators/fluid.py`, the report and
figure in tools/report/energetics.py. This module parses, converts units at the edge and prints.
"""
from __future__ import annotations

import argparse
import math
import sys

from mckibben_biped.actuators import energetics as E
from mckibben_biped.actuators.bladder import LatexBladder, LdpeBladder
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fluid import HydraulicFluid, PneumaticFluid
from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.tools.io.files import write_json
from mckibben_biped.tools.report.energetics import build_report, format_table, write_plot

# SI prefixes for the what-if options (psi goes through actuators.units).
_MM, _UM, _MPA, _GPA = 1e-3, 1e-6, 1e6, 1e9

# the default sweep, actuators/energetics.DEFAULT_PRESSURES_PA, as the psi the user would type
DEFAULT_PSI = ",".join(f"{Pa_to_psi(p):.0f}" for p in E.DEFAULT_PRESSURES_PA)


def register(subparsers):
    lat, ldp, hyd = LatexBladder(), LdpeBladder(), HydraulicFluid()
    p = subparsers.add_parser(
        "energetics",
        help="transduction efficiency of isobaric contraction cycles: oil vs air, latex vs LDPE",
        description="Efficiency = muscle work over one isobaric contraction (eps = 0 to free strain at "
                    "constant pressure) / fluid energy in (p dV + compression energy lost at the vent). "
                    "The 75 psi comparison with the paper always uses both fluids.")
    p.add_argument("--json", metavar="FILE", help="write points, the 75 psi comparison and gains as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write efficiency vs pressure and the 75 psi energy split")
    p.add_argument("--pressures-psi", nargs="+", default=[DEFAULT_PSI], metavar="P",
                   help=f"gauge pressures, space or comma separated (default {DEFAULT_PSI})")
    p.add_argument("--fluid", choices=("hydraulic", "pneumatic", "both"), default="both",
                   help="fluids to sweep (default both)")
    p.add_argument("--latex-thickness-mm", type=float, default=lat.thickness_m / _MM,
                   help="latex wall (default 1/16 in = 1.5875 mm)")
    p.add_argument("--latex-modulus-MPa", type=float, default=lat.modulus_Pa / _MPA,
                   help="latex Young's modulus (default 1.5 MPa; literature 1-2)")
    p.add_argument("--latex-clearance-mm", type=float, default=lat.clearance_m / _MM,
                   help="radial gap tube-to-braid at rest (default 0.3875 mm: 7/8 in OD tube, 23 mm braid)")
    p.add_argument("--ldpe-thickness-um", type=float, default=ldp.thickness_m / _UM,
                   help="LDPE film (default 2 mil = 50.8 um)")
    p.add_argument("--friction", type=float, default=0.0,
                   help="fraction of the ideal force lost to braid friction, both bladders (default 0)")
    p.add_argument("--air-process", choices=PneumaticFluid.PROCESSES, default="isothermal",
                   help="air compression: isothermal (default) or adiabatic compressor, aftercooled")
    p.add_argument("--bulk-modulus-GPa", type=float, default=hyd.bulk_modulus_Pa / _GPA,
                   help="effective oil (+ line) bulk modulus (default 1.5 GPa mineral oil)")
    p.add_argument("--air-fraction", type=float, default=0.0,
                   help="entrained free air in the oil, volume fraction at atmospheric (default 0)")
    p.add_argument("--dead-volume-m3", type=float, default=0.0,
                   help="line and fitting volume charged and vented with the muscle (default 0)")
    p.set_defaults(func=run)
    return p


def parse_pressures(items) -> list[float]:
    """'15,25 50' -> [15.0, 25.0, 50.0] psi; InputError names the option."""
    out = []
    for item in items:
        for tok in str(item).replace(",", " ").split():
            try:
                v = float(tok)
            except ValueError:
                raise InputError("--pressures-psi", tok, "numbers in psi gauge, > 0") from None
            if not (v > 0.0) or math.isinf(v):
                raise InputError("--pressures-psi", v, "> 0 psi gauge")
            out.append(v)
    if not out:
        raise InputError("--pressures-psi", items, "at least one pressure")
    return out


def setup_from_args(args) -> E.Setup:
    fr = args.friction
    return E.Setup(
        latex=LatexBladder(modulus_Pa=args.latex_modulus_MPa * _MPA, thickness_m=args.latex_thickness_mm * _MM,
                           clearance_m=args.latex_clearance_mm * _MM, friction=fr),
        ldpe=LdpeBladder(thickness_m=args.ldpe_thickness_um * _UM, friction=fr),
        hydraulic=HydraulicFluid(bulk_modulus_Pa=args.bulk_modulus_GPa * _GPA, air_fraction=args.air_fraction),
        pneumatic=PneumaticFluid(process=args.air_process),
        dead_volume_m3=args.dead_volume_m3,
    )


def run(args) -> int:
    from mckibben_biped.tools.io.outputs import claim_outputs
    with claim_outputs(getattr(args, "force", False), files={"--json": args.json, "--plot": args.plot}):
        return _run(args)


def _run(args) -> int:
    try:
        pressures = parse_pressures(args.pressures_psi)
        fluids = ("hydraulic", "pneumatic") if args.fluid == "both" else (args.fluid,)
        setup = setup_from_args(args)
        report = build_report(setup, pressures, fluids)
    except InputError as e:
        print(f"mckibben energetics: error: {e}", file=sys.stderr)
        return 2
    if args.json:
        write_json(args.json, report)
    if args.plot:
        write_plot(args.plot, report, setup)
    print(format_table(report))
    return 0


def main(argv=None) -> int:
    """Stand-alone entry: `python -m tools.cli.energetics ...`."""
    parser = argparse.ArgumentParser(prog="energetics")
    sub = parser.add_subparsers(required=True)
    register(sub)
    args = parser.parse_args(["energetics", *(argv if argv is not None else sys.argv[1:])])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
