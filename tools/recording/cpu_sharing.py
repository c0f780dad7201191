"""How a recording's threads share the CPUs with the run they record (tools/recording/rrd.py)."""
from __future__ import annotations

import sys
import threading


def _no_wakeup_preemption():
    """Put the calling thread, and the threads it starts from now on, under Linux's SCHED_BATCH
    policy (elsewhere: nothing). The recording's threads (this writer, and rerun's batcher and
    file writer, which inherit the policy from the thread that opens the stream) sleep most of
    the time; under the default policy each wakeup may preempt the run's thread at once where
    both cores are busy. A SCHED_BATCH thread never preempts on waking, and keeps its full
    share of the CPU (no nice level changes, so nothing is starved on a loaded machine): 10 s
    walks, interleaved, loaded machine: the run's thread was switched out involuntarily a
    median 103 times recorded against 28 unrecorded, 76 times with this (docs/recording.md)."""
    import os
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError):   # not Linux, or a policy the system refuses: the default stays
        pass


class _FastSwitching:
    """The interpreter's switch interval at SWITCH_S while at least one recording is open, and
    as it was before once none is. A thread that wants the GIL waits up to the switch interval
    (5 ms by default) before the holder is made to give it up; with a recording's writer busy
    when a chunk of the run ends, that wait was the largest part of what recording cost the
    run (docs/recording.md). Process-wide, so counted over the recordings open."""

    _lock = threading.Lock()
    _open = 0
    _saved = None

    def __init__(self):
        self._held = True
        with _FastSwitching._lock:
            if _FastSwitching._open == 0:
                _FastSwitching._saved = sys.getswitchinterval()
                sys.setswitchinterval(min(_FastSwitching._saved, SWITCH_S))
            _FastSwitching._open += 1

    def release(self):
        with _FastSwitching._lock:
            if not self._held:
                return
            self._held = False
            _FastSwitching._open -= 1
            if _FastSwitching._open == 0:
                sys.setswitchinterval(_FastSwitching._saved)


# The run's thread waits up to this for the GIL when a chunk ends while the writer holds it
# (20 chunk ends in a 10 s walk); the writer, forced to let go that often, loses a few us each.
SWITCH_S = 0.0001
