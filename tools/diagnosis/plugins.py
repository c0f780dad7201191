"""The one form of a candidate effect's parameter and the one plug-in registry, shared by the
dynamometer diagnosis (diagnosis/dyno/effects.py) and the robot diagnosis
(diagnosis/robot/effects.py).

Fields are keyword-only: the two diagnoses once had parameter forms with different
positional orders, and a call written for one must fail loudly, not read a bound as a unit.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class Param:
    """One bounded parameter of a candidate effect, in SI (the unit is in the name too)."""

    name: str
    unit: str
    lo: float
    hi: float
    start: float | None = None     # where a local fit starts (dyno)
    nominal: float | None = None   # the value that reproduces the nominal model (robot)
    ref: float | None = None       # the screening magnitude: how far a first probe moves it (robot)
    doc: str = ""
    log: bool = False              # fitted in log10 (spans decades)
    grid: tuple = ()               # starting values tried before the local fit


class Registry(dict):
    """Effects by id; registering an id twice is an error (two plug-ins would shadow each other)."""

    def register(self, effect):
        if effect.id in self:
            raise ValueError(f"effect id {effect.id!r} registered twice")
        self[effect.id] = effect
        return effect
