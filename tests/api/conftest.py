"""Fixtures of the environment tests."""
from __future__ import annotations

import pytest


@pytest.fixture
def nothing_left_installed():
    """An environment leaves its callback installed between steps; the other tests' modules
    start from plain MuJoCo."""
    yield
    import mujoco

    from mckibben_biped import env as E
    E.BipedPhysics.release_any()
    assert mujoco.get_mjcb_control() is None
