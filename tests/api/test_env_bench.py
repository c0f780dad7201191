"""The environment bench's pairing (api/env_bench.py): what it times, never how fast."""
from __future__ import annotations

import mckibben_biped  # noqa: F401 - first: it picks MuJoCo's GL backend before mujoco is imported
import json

import mujoco
import numpy as np
import pytest

from mckibben_biped import env as E
from mckibben_biped import env_bench as EB


def test_turns_step_the_same_rollout_and_leave_nothing_installed(monkeypatch):
    """Taking turns with the native references does not change the package environment's
    rollout: the same actions end its episodes at the same steps as a rollout alone, whether its
    callback stays installed, is held in bound(), or is installed per step beside another; every
    step of both sides is timed once, and no callback is left installed. Left installed, the
    timed steps install it once, as a rollout does (the first step), however many turns."""
    env = E.load(time_limit=0.3)   # 30-step episodes: dozens of resets within the 1,000 steps
    env.reset()
    ref = EB.native_env(env)
    acts = EB._actions(env)
    _, alone = EB.rollout(env, acts)
    assert len(alone) > 20 and mujoco.get_mjcb_control() is None
    slow = []   # steps that found another callback installed, or none
    install_and_step = E.BipedPhysics._install_and_step
    monkeypatch.setattr(E.BipedPhysics, "_install_and_step", lambda ph, n: (slow.append(n), install_and_step(ph, n)))
    for install, chunk, installs in (("default", EB.CHUNK, 1), ("held", 7, 0), ("per_step", 1, EB.STEPS)):
        slow.clear()
        t_ours, t_ref, t_raw, resets, r_ours, r_ref = EB.paired(env, ref, acts, install=install, chunk=chunk)
        assert len(slow) == installs, install
        assert resets == alone, install
        assert mujoco.get_mjcb_control() is None
        assert t_ours.shape == t_ref.shape == (EB.STEPS,) and np.all(t_ours > 0.0) and np.all(t_ref > 0.0)
        assert np.all(t_raw > 0.0)
        # the resets' seconds are part of the steps' they fell in: no more than those steps took
        ends = [0] + resets
        assert 0.0 < r_ours <= t_ours[ends].sum() and 0.0 < r_ref <= t_ref[ends].sum()


def _refused(capsys, argv, *names):
    """Exit 2, one line on stderr naming each of `names`, nothing on stdout, no traceback."""
    assert EB.main([str(a) for a in argv]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and "Traceback" not in err, (out, err)
    for n in names:
        assert str(n) in lines[0], (n, lines[0])
    return lines[0]


@pytest.mark.parametrize("argv, names", [
    (["--steps-per-turn", 0], ("--steps-per-turn", "0", "[1, 1000]")),
    (["--repeats", 0], ("--repeats", "0", "[1, 1000]")),
    (["--control-timestep", -1], ("--control-timestep", "-1", "(0, 1] s")),
    (["--control-timestep", "nan"], ("--control-timestep", "nan")),
])
def test_bad_bench_arguments_are_one_line_on_stderr_exit_2(capsys, monkeypatch, argv, names):
    ran = []
    monkeypatch.setattr(EB, "run", lambda *a, **k: ran.append(a) or {})
    _refused(capsys, argv, *names)
    assert ran == []


def test_json_output_is_claimed_before_the_benchmark_runs(capsys, monkeypatch, tmp_path):
    """An existing --json is refused before any timing (and kept byte for byte); --force replaces it;
    a folder is refused by name."""
    ran = []
    monkeypatch.setattr(EB, "run", lambda *a, **k: ran.append(a) or {"bench_version": -1})
    js = tmp_path / "bench.json"
    js.write_text("earlier figures")
    _refused(capsys, ["--json", js], "--json", js, "--force")
    assert js.read_text() == "earlier figures" and ran == []
    _refused(capsys, ["--json", tmp_path], "--json", "folder")
    assert ran == []
    assert EB.main(["--json", str(js), "--force"]) == 0
    assert json.loads(js.read_text()) == {"bench_version": -1} and len(ran) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench.json"]


def test_native_steps_run_under_the_package_steps_timer_state(monkeypatch):
    """MuJoCo's profiling timer: off inside the package environment's Binding (held in bound(),
    installed per step), as installed when its callback stays resident. Every mj_step of a
    turn, the package environment's and its native references', is seen with the slot's value:
    each install mode's two sides step under one and the same timer state."""
    from mckibben_biped import env_bench_turns as EBT
    from mckibben_biped.robot.binding import timer_slot
    slot = timer_slot()
    mujoco.set_mjcb_time(None)   # the bindings' default timer
    default = slot.value
    assert default
    monkeypatch.setattr(EBT, "STEPS", 60)
    env = E.load(time_limit=0.3)
    env.reset()
    ref = EB.native_env(env)
    acts = EBT._actions(env)
    ours_d = int(env.physics.data.ptr._address)
    seen = []
    real = mujoco.mj_step

    def spy(m, d, nstep=1):
        seen.append(("ours" if int(d._address) == ours_d else "native", slot.value))
        return real(m, d, nstep)
    monkeypatch.setattr(mujoco, "mj_step", spy)
    for install, off in (("default", False), ("held", True), ("per_step", True)):
        seen.clear()
        EB.paired(env, ref, acts, install=install, chunk=7, raw=install == "default")
        ours = {v for side, v in seen if side == "ours"}
        native = {v for side, v in seen if side == "native"}
        assert ours == native == ({None} if off else {default}), install
        assert slot.value == default
