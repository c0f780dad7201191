"""The default 16 s walk of every scheme at MuJoCo's default 1 ms step and at 0.5 ms: supply,
COT and the coupling gap, to show how far the figures are from a converged step
(README, Results: Closures and the coupling gap).

Run: python examples/timestep_convergence.py   (a minute or two once the step is compiled)
"""
from mckibben_biped.gaits import load_gait
from mckibben_biped.robot.model import load
from mckibben_biped.robot.results import summary
from mckibben_biped.robot.run import Runner
from mckibben_biped.robot.run_config import RunConfig

SCHEMES = ("cylinder", "cylinder_independent", "single", "bundle")


def main() -> int:
    gait = load_gait("walk")
    cot = {}
    for dt in (1e-3, 5e-4):
        for scheme in SCHEMES:
            # a Runner of its own per run: the timestep is the run model's, set before the run
            runner = Runner(load())
            runner.robot.model.opt.timestep = dt
            s = summary(runner.run(gait, RunConfig(actuation=scheme, duration_s=16.0)))
            cot[dt, scheme] = s["cot"]
            print(f"dt {dt * 1e3:.1f} ms  {scheme:21s} supply {s['supply_J']:9.1f} J  COT {s['cot']:.4f}  "
                  f"gap {s['coupling_gap_J']:6.2f} J  valid {s['valid']}")
    for scheme in SCHEMES:
        print(f"{scheme:21s} COT at 0.5 ms / at 1 ms: {cot[5e-4, scheme] / cot[1e-3, scheme]:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
