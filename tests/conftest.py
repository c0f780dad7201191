"""Shared fixtures. Runs are expensive only the first time in a process (callback compile)."""
from __future__ import annotations

import signal

import pytest


@pytest.fixture(scope="session")
def walk_compare():
    """The three schemes on the default gait at its default duration (long enough for 10 m)."""
    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking
    runs, out = walking.compare(RunConfig(gait="walk"))
    return runs, out


@pytest.fixture(autouse=True)
def _restore_signals():
    """The CLI's main() installs its own SIGINT/SIGTERM handlers; give pytest its own back."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)
