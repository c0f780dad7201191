"""The energy ledger: an observer that integrates hydraulic and mechanical power.

Names follow ../shared/CONVENTIONS.md. The per-instant split comes from
`kernels.valve_powers`; this module only integrates and reports. It never feeds
anything back into the simulation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels as K

TERMS = ("supply", "throttling", "delivered", "mechanical_positive", "mechanical_negative", "returned")


@dataclass
class Ledger:
    """Running totals in J. `add` takes powers over one interval of length dt."""

    totals: dict = field(default_factory=lambda: {k: 0.0 for k in TERMS})

    def add_port(self, dt, p_supply, p_tank, p, q):
        s, t, d, r = K.valve_powers(p_supply, p_tank, p, q)
        self.totals["supply"] += s * dt
        self.totals["throttling"] += t * dt
        self.totals["delivered"] += d * dt
        self.totals["returned"] += r * dt

    def add_mechanical(self, dt, force, velocity):
        pw = force * velocity
        if pw >= 0:
            self.totals["mechanical_positive"] += pw * dt
        else:
            self.totals["mechanical_negative"] += pw * dt

    def closure_rel(self) -> float:
        return closure_rel(self.totals)


def integrate(dt, supply_W, throttling_W, delivered_W, returned_W, mechanical_W) -> dict:
    """Totals in J from power series sampled per interval (rectangle rule, same for all terms)."""
    dt = np.broadcast_to(np.asarray(dt, dtype=float), np.shape(supply_W))
    mech = np.asarray(mechanical_W, dtype=float)
    return {
        "supply": float(np.sum(supply_W * dt)),
        "throttling": float(np.sum(throttling_W * dt)),
        "delivered": float(np.sum(delivered_W * dt)),
        "mechanical_positive": float(np.sum(np.maximum(mech, 0.0) * dt)),
        "mechanical_negative": float(np.sum(np.minimum(mech, 0.0) * dt)),
        "returned": float(np.sum(returned_W * dt)),
    }


def closure_rel(totals: dict) -> float:
    """|supply - throttling - delivered| relative to the largest of those three terms."""
    s, t, d = totals["supply"], totals["throttling"], totals["delivered"]
    scale = max(abs(s), abs(t), abs(d), 1e-300)
    return abs(s - t - d) / scale
