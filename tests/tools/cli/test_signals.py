"""Ctrl-C and SIGTERM at any moment (issue 17): exit 130 / 143, one line, no partial or stray file.

The commands run as real subprocesses and are signalled at moments spread over their life
(imports, callback compile, stepping, writing). Every output is then read back: either the
command finished (exit 0) and each output is complete and readable, or it was stopped and
none of its outputs exists, nor any hidden temporary file or lock.
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

MCKIBBEN = [sys.executable, "-m", "mckibben_biped.tools.cli.main"]


def _run_and_signal(argv, cwd, sig, delay):
    p = subprocess.Popen(MCKIBBEN + [str(a) for a in argv], cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    return p.returncode, out, err


def _all_files(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def _check_walk_outputs(tmp: Path, rc: int, err: str, sig):
    stopped = {signal.SIGINT: 130, signal.SIGTERM: 143}[sig]
    if rc == -sig:
        # Killed by the signal's default action: it landed while the interpreter itself was
        # still starting (a bare `python -c pass` takes 0.26 s on a loaded 2-core machine),
        # before any of the command's code, so there is nothing to honour and nothing made.
        # (Python's own early SIGINT handler prints its KeyboardInterrupt on the way out.)
        assert err == "" or err.rstrip().endswith("KeyboardInterrupt"), err
        assert _all_files(tmp) == ["keep.txt"]
        return
    assert rc in (0, stopped), (rc, err)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    files = _all_files(tmp)
    assert not [f for f in files if Path(f).name.startswith(".")], files    # no temp file, no lock
    if rc == stopped:
        assert len(err.strip().splitlines()) == 1, err
        assert files == ["keep.txt"], files                                  # nothing half-made
    else:
        import pyarrow.parquet as pq
        assert pq.read_table(tmp / "out" / "timeseries.parquet").num_rows > 0
        json.loads((tmp / "out" / "run.json").read_text())
        json.loads((tmp / "out" / "summary.json").read_text())
        assert (tmp / "x.rrd").stat().st_size > 0
    assert (tmp / "keep.txt").read_text() == "mine"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_walk_signalled_at_random_moments_leaves_nothing_partial(tmp_path, sig):
    rng = random.Random(17 + int(sig))
    for k, delay in enumerate([0.3] + [rng.uniform(0.5, 7.0) for _ in range(3)]):
        tmp = tmp_path / f"m{k}"
        tmp.mkdir()
        (tmp / "keep.txt").write_text("mine")
        rc, out, err = _run_and_signal(["walk", "--duration", 12, "--out", "out", "--rerun", "x.rrd"], tmp, sig,
                                       delay)
        _check_walk_outputs(tmp, rc, err, sig)


def test_synth_terminated_keeps_nothing_half_written(tmp_path):
    rng = random.Random(5)
    for k, delay in enumerate(rng.uniform(1.0, 6.0) for _ in range(2)):
        tmp = tmp_path / f"s{k}"
        tmp.mkdir()
        rc, out, err = _run_and_signal(["diagnose-synth", "set", "--effect", "braid_friction"], tmp,
                                       signal.SIGTERM, delay)
        assert rc in (0, 143) and "Traceback" not in err, err
        files = _all_files(tmp)
        assert not [f for f in files if Path(f).name.startswith(".")], files
        if rc == 0:
            rig = json.loads((tmp / "set" / "rig.json").read_text())
            for t in rig["trials"]:
                assert (tmp / "set" / t["file"]).stat().st_size > 0
        else:
            assert files == [], files      # the trial CSVs already written are removed with the folder


# Run in its own process: a KeyboardInterrupt that lands inside numba's compiler can leave
# numba's registries half-loaded for the rest of that process (a later cache load then fails
# with "generator raised StopIteration"), which a command's process never outlives but the
# test session would.
_CTRL_C_IN_COMPILE = r"""
import os, signal, sys, threading, time, io
from mckibben_biped.robot import binding
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools import walking
from mckibben_biped.tools.io import interrupts
err = io.StringIO()
real = binding._compile

def compile_and_interrupt(*a, **k):
    threading.Timer(0.05, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    return real(*a, **k)

binding._compile = compile_and_interrupt
stepped = []
interrupts.install()
saved_err, sys.stderr = sys.stderr, err
try:
    try:
        walking.walk(RunConfig(duration_s=5.0), on_chunk=lambda log: stepped.append(len(log)))
        time.sleep(1.0)   # (only if the walk returned: let a late signal land here)
        raised = False
    except KeyboardInterrupt:
        raised = True
finally:
    sys.stderr = saved_err
print("raised", raised)
print("ignored", "Exception ignored" in err.getvalue())
print("pending", interrupts.pending() == signal.SIGINT)
print("stepped", stepped in ([], [0]), stepped)
print("stderr", repr(err.getvalue()[-1500:]))
"""


def test_ctrl_c_inside_the_numba_compile_is_honoured():
    """The signal arrives while the callbacks compile (where llvmlite's ctypes callbacks
    swallow a KeyboardInterrupt): the walk must still stop, before stepping, without a traceback."""
    p = subprocess.run([sys.executable, "-c", _CTRL_C_IN_COMPILE], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in p.stdout.strip().splitlines())
    assert lines["raised"] == "True"          # the walk stopped with a KeyboardInterrupt
    assert lines["ignored"] == "False", lines["stderr"]   # and printed no 'Exception ignored' traceback
    assert lines["pending"] == "True"         # the signal is remembered for the CLI's exit status
    assert lines["stepped"].startswith("True"), lines["stepped"]   # nothing stepped


def test_two_walks_into_one_folder_at_once(tmp_path):
    """One writes its run; the other is refused (locked, or finding the first's run), exit 2."""
    procs = [subprocess.Popen(MCKIBBEN + ["walk", "--duration", "2", "--fibers", str(n), "--out", "r"], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for n in (2, 4)]
    errs = [p.communicate(timeout=120)[1] for p in procs]
    res = [(p.returncode, e) for p, e in zip(procs, errs)]
    assert sorted(rc for rc, _ in res) == [0, 2], res
    err = next(e for rc, e in res if rc == 2)
    assert len(err.strip().splitlines()) == 1 and ("in use" in err or "already holds" in err), err
    fibers = next(n for (rc, _), n in zip(res, (2, 4)) if rc == 0)
    assert json.loads((tmp_path / "r" / "run.json").read_text())["config"]["fibers"] == fibers
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["run.json", "summary.json", "timeseries.parquet"]
