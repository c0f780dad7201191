"""The step logs into the array it is given (layout.Buffers.log_into): a run's own log, in place."""
import mujoco
import numpy as np
import pytest

from mckibben_biped.gaits import load_gait
from mckibben_biped.robot import layout as L
from mckibben_biped.robot.run import RunConfig, fill_buffers, initial_state
from mckibben_biped.tools import walking


def _steps_logged(r, steps, target=None):
    cyc = load_gait("walk")
    cfg = RunConfig(actuation="bundle", duration_s=1.0, speed_scale=1.0, compiled=r.binding.compiled)
    fill_buffers(r.buf, r.robot, cyc, cfg, 0.84)
    initial_state(r.robot, r.d, cyc, cfg, 0.84)
    r.buf.log_into(target)
    try:
        r.buf.S[L.S_LOG_BASE] = r.buf.S[L.S_STEP]
        with r.binding:
            mujoco.mj_step(r.robot.model, r.d, nstep=steps)
    finally:
        r.buf.log_into(None)
    return r.buf.LOG.copy()


@pytest.mark.parametrize("compiled", [True, False])
def test_rows_land_in_the_target_as_they_would_in_the_log_buffer(compiled):
    r = walking.runner(None, compiled=compiled)
    n = 120 if compiled else 30
    into_buffer = _steps_logged(r, n)[:n]
    target = np.zeros((n + 5, r.buf.LOG.shape[1]))
    left = _steps_logged(r, n, target)
    np.testing.assert_array_equal(target[:n], into_buffer)   # the same rows, bit for bit
    assert np.all(target[n:] == 0.0)                         # nothing past the steps taken
    assert np.all(left == 0.0)                               # and nothing into the buffer meanwhile
    assert r.buf.log is r.buf.LOG and r.buf.LOG_AT[0] == r.buf.LOG.ctypes.data
    assert r.buf.S[L.S_LOG_CAP] == r.buf.LOG.shape[0]


def test_the_target_stops_at_its_last_row():
    """Steps past the target's rows are not logged (no write beyond the array)."""
    r = walking.runner(None)
    guard = np.full((14, r.buf.LOG.shape[1]), 7.0)
    target = guard[2:12]            # a C-contiguous block with a sentinel row band either side
    _steps_logged(r, 40, target)
    assert np.all(guard[:2] == 7.0) and np.all(guard[12:] == 7.0)
    assert np.all(target[:, L.L_TIME] == np.arange(10) * r.robot.model.opt.timestep)


def test_a_target_of_the_wrong_shape_is_refused():
    r = walking.runner(None)
    with pytest.raises(ValueError, match="columns"):
        r.buf.log_into(np.zeros((10, r.buf.LOG.shape[1] - 1)))
    with pytest.raises(ValueError, match="columns"):
        r.buf.log_into(np.zeros((10, r.buf.LOG.shape[1]), dtype=np.float32))
    assert r.buf.log is r.buf.LOG


def test_a_run_leaves_the_step_logging_into_its_buffer_again():
    r = walking.runner(None)
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.6))
    assert r.buf.log is r.buf.LOG and r.buf.LOG_AT[0] == r.buf.LOG.ctypes.data
    assert res.log.shape[0] == 600 and not np.shares_memory(res.log, r.buf.LOG)
    assert np.all(np.diff(res.log[:, L.L_TIME]) > 0.0) and res.log[0, L.L_TIME] == 0.0


def test_environment_buffers_log_into_their_own_block():
    """env_buffers re-views every state array into one block (one-copy resets): the compiled
    step must then log into LOG's view there, not the freed array the address pointed at
    before (that was a segfault), and LOG_AT (an address) is not part of the state copied."""
    from mckibben_biped.robot import env_step as ES
    r = walking.runner(None, compiled=True)
    buf = ES.env_buffers(r.robot.model)
    block = ES._block(buf)
    assert buf.log is buf.LOG and buf.LOG_AT[0] == buf.LOG.ctypes.data
    assert np.shares_memory(buf.LOG, block) and not np.shares_memory(buf.LOG_AT, block)
    assert buf.LOG_AT.dtype == np.int64 and buf.LOG_AT[1] == buf.LOG.shape[0] == 1
    start = ES.episode_start(buf)
    buf.LOG[...] = 7.0
    ES.restore_episode_start(buf, start)
    assert np.all(buf.LOG == 0.0) and buf.LOG_AT[0] == buf.LOG.ctypes.data
