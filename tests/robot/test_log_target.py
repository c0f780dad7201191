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
    buf = ES.env_buffers(r.robot.model, r.robot.nact)
    block = ES._block(buf)
    assert buf.log is buf.LOG and buf.LOG_AT[0] == buf.LOG.ctypes.data
    assert np.shares_memory(buf.LOG, block) and not np.shares_memory(buf.LOG_AT, block)
    assert buf.LOG_AT.dtype == np.int64 and buf.LOG_AT[1] == buf.LOG.shape[0] == 1
    start = ES.episode_start(buf)
    buf.LOG[...] = 7.0
    ES.restore_episode_start(buf, start)
    assert np.all(buf.LOG == 0.0) and buf.LOG_AT[0] == buf.LOG.ctypes.data


def _walk(actuation="bundle", duration_s=0.6):
    return walking.walk(RunConfig(gait="walk", actuation=actuation, duration_s=duration_s))


def test_a_run_reuses_the_last_runs_log_once_nothing_holds_it():
    """Runner._fresh_log: the memory of a log nobody refers to any more is the next run's log
    (no fresh pages for the kernel to fault in), zeroed first, so the run's rows are those of
    a run into a new array, the other scheme's columns included."""
    held = _walk("bundle")                    # held: the next run cannot have its memory
    ref = held.log.copy()
    cyl = _walk("cylinder")                   # a new log; then let go
    assert not np.shares_memory(cyl.log, held.log)
    addr = cyl.log.ctypes.data
    del cyl
    again = _walk("bundle")                   # into the cylinder run's memory, zeroed
    assert again.log.ctypes.data == addr
    np.testing.assert_array_equal(again.log, ref)
    np.testing.assert_array_equal(held.log, ref)   # the held run's log is untouched


def test_a_view_or_another_length_keeps_a_log_from_being_reused():
    first = _walk()
    rows = first.log[:50]                     # a view of the log outlives its result
    keep = rows.copy()
    addr = first.log.ctypes.data
    del first
    second = _walk()
    assert second.log.ctypes.data != addr and np.array_equal(rows, keep)
    del rows, second
    third = _walk(duration_s=0.7)             # another length: a new array of its own shape
    assert third.log.shape[0] == 700


def test_a_fall_truncated_log_is_a_view_that_holds_its_memory():
    """A run that falls returns a view of its log: it too keeps the memory from the next run."""
    r = walking.runner(None)
    log = r._fresh_log(600)
    view = log[:100]
    del log
    assert not np.shares_memory(r._fresh_log(600), view)


def test_the_log_is_allocated_without_numpys_huge_page_hint_and_the_switch_restored():
    from mckibben_biped.robot import run as RUN
    before = RUN._multiarray._get_madvise_hugepage()
    seen = []
    with RUN._no_hugepages():
        seen.append(RUN._multiarray._get_madvise_hugepage())
    assert seen == [False] and RUN._multiarray._get_madvise_hugepage() == before


def test_the_fall_check_finds_the_row_the_row_wise_test_finds():
    """run._fall_check against the row-wise test it stands for (torso below FALL_TORSO_Z_M, or a
    hip or knee origin within CAPSULE_RADIUS_M of the floor), NaN rows included: same row, or none."""
    from mckibben_biped.robot import run as RUN
    r = walking.runner(None)
    nact, rest = r.robot.nact, r.robot.torso_rest_z_m
    legz = L.l_legz(nact)
    fallen = RUN._fall_check(nact, rest)

    def row_wise(seg):
        bad = (seg[:, L.L_Z] + rest < RUN.FALL_TORSO_Z_M) | (
            seg[:, legz:legz + 6][:, [0, 1, 3, 4]].min(axis=1) < RUN.CAPSULE_RADIUS_M)
        return int(np.argmax(bad)) if bad.any() else None
    rng = np.random.default_rng(3)
    cols = r.buf.LOG.shape[1]
    found = set()
    for trial in range(400):
        seg = np.zeros((50, cols))
        seg[:, L.L_Z] = RUN.FALL_TORSO_Z_M - rest + rng.uniform(0.001, 0.3, 50)
        seg[:, legz:legz + 6] = rng.uniform(RUN.CAPSULE_RADIUS_M + 1e-4, 0.5, (50, 6))
        for _ in range(rng.integers(0, 3)):   # rows down: the torso, a hip or knee, or the ankle (not counted)
            i, what = rng.integers(50), rng.integers(3)
            if what == 0:
                seg[i, L.L_Z] = RUN.FALL_TORSO_Z_M - rest - 0.01
            else:
                seg[i, legz + (rng.choice([0, 1, 3, 4]) if what == 1 else rng.choice([2, 5]))] = 0.01
        for _ in range(rng.integers(0, 3)):   # NaN anywhere the check reads
            seg[rng.integers(50), rng.choice([L.L_Z, legz, legz + 1, legz + 3, legz + 4])] = np.nan
        want = row_wise(seg)
        assert fallen(seg) == want, trial
        found.add(want is None)
    assert found == {True, False}   # both kinds of chunk were drawn
    assert fallen(np.zeros((0, cols))) is None


def test_a_log_over_the_size_kept_is_let_go_with_its_result(monkeypatch):
    from mckibben_biped.robot import run as RUN
    r = walking.runner(None)
    cols = r.buf.LOG.shape[1]
    monkeypatch.setattr(RUN, "SPARE_LOG_MAX_BYTES", 600 * cols * 8)
    assert r._fresh_log(600) is r._spare_log      # at the size kept: kept for the next run
    big = r._fresh_log(601)
    assert big.shape == (601, cols) and not big.any() and r._spare_log is None   # over it: not kept


def test_table_rows_match_the_modulo_rows_at_the_edges():
    """layout.table_rows wraps with a compare where the index is in [0, n]; elsewhere (a
    phase outside [0, 1]) it falls back to %, so its rows are those of (i, i + 1) mod n
    everywhere, phase exactly 1.0, negative phases and a one-row table included."""
    import math
    from mckibben_biped.robot import layout as L
    for n in (1, 2, 3, 7, 64, 1000):
        for phase in (0.0, 1e-17, 0.5, 1.0 - 1e-16, 1.0, -1e-17, -0.3, -2.7, 5e-324, 1.7):
            i = int(math.floor(phase * n))
            want = (i % n, (i + 1) % n, phase * n - i)
            assert L.table_rows.py_func(phase, n) == want, (n, phase)


@pytest.mark.parametrize("actuation", ["bundle", "single", "cylinder", "cylinder_independent"])
def test_a_reused_log_keeps_nothing_of_the_run_before(actuation):
    """A reused log is zeroed only in the columns the step leaves alone (Runner._fresh_log):
    filled with NaN before the run, it must come back with no NaN, and equal, bit for bit,
    the log of the same run on a new zeroed array."""
    r = walking.runner(None, compiled=True)
    cfg = RunConfig(actuation=actuation, duration_s=0.5)
    walking.walk(cfg)                    # its log becomes the runner's spare once let go
    spare = r._spare_log
    assert spare is not None
    spare.fill(np.nan)                   # what a previous run could have left anywhere
    del spare
    reused = walking.walk(cfg)
    assert reused.log is r._spare_log    # the spare was taken, not a new array
    assert not np.isnan(reused.log).any()
    r._spare_log = None                  # the next run gets a new zeroed array
    fresh = walking.walk(cfg)
    assert fresh.log is not reused.log
    np.testing.assert_array_equal(reused.log, fresh.log)
    # the columns left alone are the other scheme's actuators, and they read 0
    other = r.robot.muscle_act.ravel() if actuation.startswith("cylinder") else r.robot.cylinder_act
    for a in other:
        c0 = L.L_ACT0 + int(a) * L.L_ACT_STRIDE
        assert np.all(reused.log[:, c0:c0 + L.L_ACT_STRIDE] == 0.0)
