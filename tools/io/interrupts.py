"""Ctrl-C and SIGTERM, honoured at any moment.

`install()` (called first thing by the CLI) makes SIGINT and SIGTERM raise
`Interrupted`, a KeyboardInterrupt, so that every `finally` and every temporary-file
cleanup runs for SIGTERM exactly as for Ctrl-C. The signal is also remembered:
numba's compiler, MuJoCo's model loading and some imports can swallow or wrap a
KeyboardInterrupt raised inside them, so `check()` re-raises a remembered signal and
long operations call it at their boundaries (after the callbacks compile, after each
simulated chunk, before outputs are written). The CLI then prints one line and exits
with 130 (SIGINT) or 143 (SIGTERM), the shells' 128 + signal number.
"""
from __future__ import annotations

import signal
import sys

_pending: list[int] = []


class Interrupted(KeyboardInterrupt):
    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _handler(signum, frame):
    _pending.append(signum)
    raise Interrupted(signum)


def _quiet_unraisable(hook):
    """llvmlite calls back into Python through ctypes while numba compiles; a Ctrl-C landing
    there cannot propagate and Python would print it as an 'Exception ignored' traceback.
    It is remembered (check() raises it at the next boundary), so it is not printed."""
    def unraisable(u):
        if isinstance(u.exc_value, KeyboardInterrupt) and _pending:
            return
        hook(u)
    unraisable.quiet = True
    return unraisable


def install():
    """Main thread only. Replaces an inherited SIG_IGN too: a user's Ctrl-C is always meant."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _handler)
    if not getattr(sys.unraisablehook, "quiet", False):
        sys.unraisablehook = _quiet_unraisable(sys.unraisablehook)


def ignore():
    """From here on SIGINT and SIGTERM are ignored: the command's work is done."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)


def pending() -> int | None:
    """The first signal received, or None."""
    return _pending[0] if _pending else None


def check():
    """Raise again for a signal that arrived while something swallowed the exception."""
    if _pending:
        raise Interrupted(_pending[0])


def clear():
    """The signal has been reported and acted on (e.g. a sweep printed its own line)."""
    _pending.clear()


def exit_status(signum: int | None) -> int:
    return 128 + int(signum or signal.SIGINT)


def name(signum: int | None) -> str:
    return "terminated (SIGTERM)" if signum == signal.SIGTERM else "interrupted"
