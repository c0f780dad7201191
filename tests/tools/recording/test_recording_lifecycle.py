"""A recording's life in its process: no file left on an abort or an error, the switch interval
while it is open, its threads' scheduling policy, and rerun's threads let go after it closes."""
from __future__ import annotations

import pytest

rr = pytest.importorskip("rerun")
import numpy as np  # noqa: E402

from mckibben_biped.robot.run import RunConfig  # noqa: E402
from mckibben_biped.tools import walking  # noqa: E402
from mckibben_biped.tools.recording import rrd as recording  # noqa: E402


def test_abort_leaves_nothing(tmp_path):
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=1.0)
    rec = recording.Recording(tmp_path / "gone.rrd", walking.runner(None).robot, cfg)
    rec.feed(np.zeros((0, 1)))
    rec.abort()
    assert list(tmp_path.iterdir()) == []


def test_an_error_in_the_run_leaves_no_file(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("the run failed")
    monkeypatch.setattr(walking, "walk", boom)
    with pytest.raises(RuntimeError, match="the run failed"):
        recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=1.0), tmp_path / "x.rrd")
    assert list(tmp_path.iterdir()) == []


def test_switch_interval_short_while_a_recording_is_open_and_restored(tmp_path):
    import sys
    before = sys.getswitchinterval()
    seen = []
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=1.0)
    rec = recording.Recording(tmp_path / "a.rrd", walking.runner(None).robot, cfg)
    other = recording.Recording(tmp_path / "b.rrd", walking.runner(None).robot, cfg)

    def feed(log):
        seen.append(sys.getswitchinterval())
        rec.feed(log)
    rec.finish(walking.walk(cfg, on_chunk=feed))
    assert max(seen) <= recording.SWITCH_S < before
    assert sys.getswitchinterval() <= recording.SWITCH_S     # `other` is still open
    other.abort()
    assert sys.getswitchinterval() == before
    assert [p.name for p in tmp_path.iterdir()] == ["a.rrd"]


@pytest.mark.skipif(not hasattr(__import__("os"), "SCHED_BATCH"), reason="SCHED_BATCH is Linux's")
def test_recording_threads_under_sched_batch_and_the_run_thread_not(tmp_path):
    """The writer thread, and rerun's file writer that it starts, run under SCHED_BATCH (they
    never preempt the run's thread on waking); the caller's thread keeps its policy."""
    import os
    import time as _time
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=1.0)
    before = os.sched_getscheduler(0)
    rec = recording.Recording(tmp_path / "a.rrd", walking.runner(None).robot, cfg)
    policies = {}

    def file_writers():
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/comm") as fh:
                    if fh.read().strip() == "file_writer":
                        yield int(tid)
            except FileNotFoundError:   # a thread that ended meanwhile
                pass

    def feed(log):
        rec.feed(log)
        if len(log) and not policies:
            # the writer opens the stream (and rerun starts the file sink) in its first piece of
            # work: wait for that here, the run waits meanwhile
            t_end = _time.monotonic() + 30.0
            while not list(file_writers()) and _time.monotonic() < t_end:
                _time.sleep(0.01)
            policies["writer"] = os.sched_getscheduler(rec._thread.native_id)
            policies["file_writer"] = {os.sched_getscheduler(t) for t in file_writers()}
    rec.finish(walking.walk(cfg, on_chunk=feed))
    assert policies.get("writer") == os.SCHED_BATCH
    assert policies.get("file_writer") == {os.SCHED_BATCH}
    assert os.sched_getscheduler(0) == before != os.SCHED_BATCH


def _rerun_threads():
    """How many of this process's threads are rerun's batchers and forwarding threads (Linux's
    /proc names them "ChunkBatcher::c..." and "RecordingStream...")."""
    import os
    n = 0
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/comm") as fh:
                n += fh.read().startswith(("ChunkBatcher", "RecordingStream"))
        except FileNotFoundError:   # a thread that ended meanwhile
            pass
    return n


@pytest.mark.skipif(not __import__("os").path.isdir("/proc/self/task"), reason="counts threads in Linux's /proc")
def test_rerun_threads_do_not_pile_up_over_many_recordings(tmp_path):
    """rerun ends a closed stream's threads only when its list of streams is swept; without the
    sweep at each opening (streams.release_closed_recordings, with release_streams as the CLI and the
    bench open their recordings) and the blueprint stream's disconnect (static_content._save),
    every recording left four idle threads in the process."""
    assert rr.get_global_data_recording() is None
    cfg = RunConfig(gait="walk", actuation="bundle", duration_s=0.3)
    counts = []
    for i in range(5):
        recording.walk_recorded(cfg, tmp_path / f"r{i}.rrd", release_streams=True)
        counts.append(_rerun_threads())
    assert counts[-1] <= counts[1], counts   # bounded, not four more per recording


def test_a_global_recording_is_left_alone(tmp_path):
    """The sweep clears the process's global recording, so it is not run while one is set
    (rr.init's): the user's recording stays global and keeps taking rows during the walk (a
    thread logs to it while the walk and its recording run, the sweep on)."""
    import threading
    user = rr.RecordingStream("mckibben-biped-test-user", send_properties=False)
    rr.set_global_data_recording(user)
    stop, logged = threading.Event(), []

    def log_meanwhile():
        while not stop.is_set():
            rr.log("user/value", rr.Scalars(float(len(logged))))   # to the global recording
            logged.append(1)
            stop.wait(0.005)
    try:
        user_file = tmp_path / "user.rrd"
        user.save(user_file)
        t = threading.Thread(target=log_meanwhile)
        t.start()
        try:
            recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=0.3), tmp_path / "w.rrd",
                                    release_streams=True)
            during = len(logged)
        finally:
            stop.set()
            t.join()
        got = rr.get_global_data_recording()
        assert got is not None and got.get_recording_id() == user.get_recording_id()
        user.disconnect()
    finally:
        rr.set_global_data_recording(None)
    assert during > 0
    from rerun.chunk import RrdReader
    rows = sum(ch.num_rows for ch in RrdReader(str(user_file)).store().stream() if str(ch.entity_path) == "/user/value")
    assert rows == len(logged), (rows, len(logged))   # every row logged during the walk reached the file


def test_a_failing_stream_of_the_callers_does_not_cost_the_recording(tmp_path, monkeypatch):
    """The sweep flushes every live stream in the process and raises when one's sink failed (a
    caller's own stream connected to a viewer that is not there made it raise after about 1 s,
    and the recording was lost). Here rerun's sweep is a stand-in that raises as that one did:
    the walk recorded with the sweep on still writes a file that rerun's verify accepts."""
    import rerun_bindings
    from rrd_files import verify
    calls = []

    def failing_sweep():
        calls.append(1)
        raise RuntimeError("a stream's sink failed to flush")
    monkeypatch.setattr(rerun_bindings, "flush_and_cleanup_orphaned_recordings", failing_sweep)
    assert rr.get_global_data_recording() is None   # else the sweep is left out
    out = tmp_path / "w.rrd"
    recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=0.3), out, release_streams=True)
    assert calls == [1]   # the sweep ran, once, and raised
    assert out.is_file() and out.stat().st_size > 0
    verify([out])
