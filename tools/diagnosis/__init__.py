"""Sim-to-real gap diagnosis. Dynamometer trial sets: `diagnose(dataset_dir)`, `blind_benchmark()`.

Imports are lazy so that `tools.cli.main` can register the subcommands without loading numba/scipy.
"""
from __future__ import annotations

__all__ = ["diagnose", "blind_benchmark", "make_trial_set", "REGISTRY"]


def __getattr__(name):
    if name == "diagnose":
        from mckibben_biped.tools.diagnosis.dyno.diagnose import diagnose
        return diagnose
    if name == "blind_benchmark":
        from mckibben_biped.tools.diagnosis.dyno.blind_benchmark import blind_benchmark
        return blind_benchmark
    if name == "make_trial_set":
        from mckibben_biped.tools.diagnosis.dyno.synthetic_trials import make_trial_set
        return make_trial_set
    if name == "REGISTRY":
        from mckibben_biped.tools.diagnosis.dyno.effects import REGISTRY
        return REGISTRY
    raise AttributeError(name)
