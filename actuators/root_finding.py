"""The one bracketed root finder of the components (Illinois regula falsi)."""
from __future__ import annotations

from .jit_modes import jit_inline


@jit_inline
def illinois(residual, args, lo, hi, f_lo, f_hi, f_tol, x_tol, x_tol_rel, max_iter):
    """Illinois regula falsi for the root of residual(x, args), increasing in x, in [lo, hi] with
    f_lo = residual(lo) < 0 < f_hi = residual(hi): the one bracketed solver of every component
    (the fiber's pressure for a tension, the supply node's backward-Euler pressure).

    Each iterate is the secant of the bracket's ends, which never leaves it; when the same end
    moves twice running, the other end's residual is halved (the Illinois rule), which keeps the
    convergence superlinear where plain regula falsi would creep from one side. Stops at an
    iterate with |residual| <= f_tol, or once the bracket it was taken from is no wider than
    x_tol + x_tol_rel * hi. Returns (the last iterate, the bracket's upper end, converged)."""
    side = 0
    x = hi
    for _ in range(max_iter):
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        fx = residual(x, args)
        if abs(fx) <= f_tol or hi - lo <= x_tol + x_tol_rel * hi:
            return x, hi, True
        if fx > 0.0:
            hi, f_hi = x, fx
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = x, fx
            if side == -1:
                f_hi *= 0.5
            side = -1
    return x, hi, False
