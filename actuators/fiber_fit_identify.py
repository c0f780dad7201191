"""The fiber fit's identifiability rules (actuators/fiber_fit.py; docs/fiber_fit.md,
Identifiability): which parameters the data do not determine, and why, from the covariance
and singular values at the solution (actuators/fiber_fit_intervals.py)."""
from __future__ import annotations

import numpy as np

from .fiber_fit_intervals import Z95, covariance, curve_band
from .fiber_fit_model import Model, bounds

RANK_TOL = 1e-6     # singular-value ratio of the column-normalised Jacobian below which a direction is null
REL_CI_MAX = 0.10   # a 95 % interval wider than +-10 % of the value: not identified


def identifiability(model: Model, r, P_grid):
    cov, sv, vt, norms, s2 = covariance(r)
    flags = {}
    for i, name in enumerate(model.names):
        if norms[i] == 0:
            flags[name] = "the residuals do not depend on it" + (
                " (no flow through a moving fiber in these tests; the tuned force has no r0)"
                if name == "r0_m" else "")
    null = np.flatnonzero(sv < RANK_TOL * sv[0])
    for k in null:
        v = vt[k]
        members = [model.names[i] for i in np.flatnonzero(np.abs(v) > 0.2) if norms[i] > 0]
        for name in members:
            others = [m for m in members if m != name]
            flags.setdefault(name, "confounded with " + ", ".join(others) if others else "rank-deficient")
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    for i in np.flatnonzero(np.isinf(sd)):
        flags.setdefault(model.names[i], "the data do not determine it (a null direction of the Jacobian)")
    d = model.deg + 1
    for i, name in enumerate(model.free_geom):
        j = 2 * d + i
        val = r.x[j]
        if name not in flags and Z95 * sd[j] > REL_CI_MAX * abs(val):
            lo, hi = bounds(model)
            at_bound = val <= lo[j] * (1 + 1e-6) or val >= hi[j] * (1 - 1e-6)
            flags[name] = (f"95 % interval +-{Z95 * sd[j]:.3g} around {val:.4g} is wider than {REL_CI_MAX:.0%}"
                           + (" (the estimate ran to its bound)" if at_bound else ""))
    for which, key in (("blocked", "blocked_force_fit"), ("strain", "free_strain_fit")):
        names = [n for n in model.names if n.startswith(key)]
        if any(n in flags for n in names):
            flags[key] = "; ".join(sorted({flags[n] for n in names if n in flags}))
            continue
        val, half = curve_band(model, r.x, cov, which, P_grid)
        rel = float(np.max(half / np.maximum(np.abs(val), 1e-300)))
        if rel > REL_CI_MAX:
            flags[key] = f"95 % band reaches +-{rel:.0%} of the curve over the tested pressures"
    return cov, sd, sv, s2, flags
