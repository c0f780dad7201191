"""Fixtures of the recording tests: a recorded 2 s walk read back, and rerun's own check of every
recording a test makes."""
from __future__ import annotations

import pytest

pytest.importorskip("rerun")


@pytest.fixture(scope="package")
def run_and_rrd(tmp_path_factory):
    """(run, path, reader, temporal, static) of a 2 s bundle walk written by write_rrd, once for
    every test module of this folder that reads it."""
    from rerun.chunk import RrdReader
    from rrd_files import read, verify

    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking
    from mckibben_biped.tools.recording import rrd as recording
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=2.0))
    path = tmp_path_factory.mktemp("rrd") / "walk.rrd"
    recording.write_rrd(res, path)
    verify([path])
    temporal, static = read(path)
    return res, path, RrdReader(str(path)), temporal, static


@pytest.fixture(autouse=True)
def _every_recording_verified(tmp_path):
    """After each test, `rerun rrd verify` on every .rrd the test left in its tmp_path."""
    yield
    files = sorted(tmp_path.rglob("*.rrd"))
    if files:
        from rrd_files import verify
        verify(files)
