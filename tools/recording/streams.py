"""rerun's list of streams swept as a recording opens, so that the threads of the streams
closed before end (tools/recording/rrd.py, `Recording(release_streams=True)`)."""
from __future__ import annotations


def release_closed_recordings(rr):
    """Let rerun end the threads of the streams this process no longer holds. rerun keeps every
    stream it makes in a list of its own, and a dropped stream's threads (its batcher, which
    wakes every 200 ms, and its forwarding thread) end only when that list is swept, which
    `rr.init` does and a `RecordingStream` made directly never does: a process that recorded
    many walks (the bench, a sweep) kept four idle threads per recording, two of the data
    stream's and two of its blueprint stream's (static_content._save). Run by the writer as it
    opens the next recording, so the run does not wait for it; only the last recording's
    threads stay.

    Only with `Recording(release_streams=True)`, where the project owns the process: the sweep
    runs flush_blocking() on every live stream in the process, with no timeout, so it can block
    on a stream that is not ours (a viewer connection that never answers: about 1 s, then it
    raises), and it clears the process's global recording. It is left out where a global
    recording is set (`rr.init`'s, whose next `rr.init` sweeps), but that check and the sweep
    are two steps: an `rr.init` in another thread between them would have its global cleared,
    one more reason it is not for a library caller's process. Best effort: a stream that
    fails to flush (RuntimeError) costs only the sweep, never the recording being opened.
    Without the call (a rerun other than 0.41) the threads stay as before."""
    import rerun_bindings as bindings
    sweep = getattr(bindings, "flush_and_cleanup_orphaned_recordings", None)
    if sweep is not None and rr.get_global_data_recording() is None:
        try:
            sweep()
        except RuntimeError:
            pass   # another stream's sink failed (its owner sees it); ours has not been made yet
