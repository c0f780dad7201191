"""Nothing lost, nothing read that was not asked for (issue 17): each reproduction of the issue.

Every case runs the real command line in-process (`tools.cli.main.main`) in a fresh folder and
checks what a user would see: exit status 2 and exactly one line naming the file and the
field, or the earlier output still there byte for byte, or the right input used.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from mckibben_biped.gaits import load_gait, write_gait_csv

from cli_calls import cli, refused, snapshot  # noqa: E402


# ----------------------------------------------------------------------------- protected outputs

def test_second_walk_never_replaces_the_first_without_force(capsys, tmp_path):
    out = tmp_path / "r"
    assert cli(capsys, "walk", "--duration", 0.3, "--fibers", 2, "--out", out)[0] == 0
    before = snapshot(out)
    line = refused(capsys, "walk", "--duration", 0.3, "--fibers", 4, "--out", out, names=("--out", "--force"))
    assert "run.json" in line          # says what exists
    assert snapshot(out) == before
    assert cli(capsys, "walk", "--duration", 0.3, "--fibers", 4, "--out", out, "--force")[0] == 0
    assert json.loads((out / "run.json").read_text())["config"]["fibers"] == 4
    assert not list(out.glob(".*"))     # no lock and no temp file left


def test_synth_never_replaces_a_trial_set(capsys, tmp_path):
    d = tmp_path / "set"
    d.mkdir()
    (d / "rig.json").write_text("{}")
    refused(capsys, "diagnose-synth", d, names=("OUTDIR", "rig.json"))
    assert (d / "rig.json").read_text() == "{}"


def test_a_lock_refuses_a_second_writer_and_a_stale_lock_is_taken_over(capsys, tmp_path):
    from mckibben_biped.tools.io.outputs import LOCK_NAME
    out = tmp_path / "r"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{os.getppid()}\n")     # a live process holds it
    refused(capsys, "walk", "--duration", 0.3, "--out", out, names=("in use", str(os.getppid())))
    dead = 2 ** 22 + 12345                                  # above Linux's pid_max default: never alive
    (out / LOCK_NAME).write_text(f"{dead}\n")
    (out / f".run.json.{dead}.tmpabcdefgh.json").write_text("half")   # a crashed writer's temp file
    assert cli(capsys, "walk", "--duration", 0.3, "--out", out)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == ["run.json", "summary.json", "timeseries.parquet"]


@pytest.mark.parametrize("argv,flag", [
    (("walk", "--duration", 300, "--out", "afile"), "--out"),
    (("walk", "--duration", 300, "--rerun", "adir"), "--rerun"),
    (("walk", "--duration", 300, "--out", "afile/sub"), "--out"),
    (("compare", "--duration", 300, "--json", "adir"), "--json"),
    (("dyno", "spring", "--json", "adir"), "--json"),
    (("dyno", "spring", "--plots", "afile/p"), "--plots"),
    (("diagnose", "DATASET", "--json", "adir"), "--json"),
    (("diagnose", "DATASET", "--report", "afile"), "--report"),
    (("diagnose-synth", "afile"), "OUTDIR"),
    (("sweep", "spec.toml", "--out", "afile"), "--out"),
    (("energetics", "--json", "adir"), "--json"),
])
def test_output_paths_are_checked_before_anything_runs(capsys, tmp_path, monkeypatch, argv, flag):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("keep")
    (tmp_path / "adir").mkdir()
    (tmp_path / "spec.toml").write_text("[grid]\nfibers = [1, 2]\n")
    import mckibben_biped.tools.walking as W
    monkeypatch.setattr(W, "walk", lambda *a, **k: pytest.fail("simulated before the output check"))
    refused(capsys, *argv, names=(flag,))
    assert (tmp_path / "afile").read_text() == "keep"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_output_folder(capsys, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        refused(capsys, "dyno", "spring", "--json", ro / "x.json", names=("--json", "writ"))
    finally:
        ro.chmod(0o700)


# ----------------------------------------------------------------------------- contained inputs

def _synth(tmp_path) -> Path:
    from mckibben_biped.tools.diagnosis.dyno import synthetic_trials as synth
    d = tmp_path / "set"
    synth.make_trial_set(d, None, seed=3)
    return d


def _edit_rig(d: Path, fn):
    rig = json.loads((d / "rig.json").read_text())
    fn(rig)
    (d / "rig.json").write_text(json.dumps(rig))


@pytest.mark.parametrize("name", ["/etc/passwd", "../../../../../etc/passwd", "../outside.csv"])
def test_trial_files_must_lie_inside_the_dataset(capsys, tmp_path, name):
    d = _synth(tmp_path)
    (tmp_path / "outside.csv").write_text("SECRET-FIRST-LINE\n")
    _edit_rig(d, lambda r: r["trials"][0].update(file=name))
    line = refused(capsys, "diagnose", d, names=("trials[0].file", "inside"))
    assert "root:" not in line and "SECRET" not in line


def test_supply_above_rating_and_negated_force_refused(capsys, tmp_path):
    d = _synth(tmp_path)
    _edit_rig(d, lambda r: r.update(supply_pressure_Pa=1e12))
    refused(capsys, "diagnose", d, names=("supply_pressure_Pa", "rating"))
    d2 = tmp_path / "neg"
    shutil.copytree(_synth(tmp_path / "b"), d2)
    trial = d2 / json.loads((d2 / "rig.json").read_text())["trials"][0]["file"]
    lines = trial.read_text().splitlines()
    j = lines[0].split(",").index("force_N")
    rows = [lines[0]] + [",".join(f"{-float(c):.9g}" if k == j else c for k, c in enumerate(r.split(",")))
                         for r in lines[1:]]
    trial.write_text("\n".join(rows) + "\n")
    refused(capsys, "diagnose", d2, names=("force_N", "negated"))


def test_synth_magnitudes_validated(capsys, tmp_path):
    for m in ("nan", "-5", "inf", "1e9"):
        refused(capsys, "diagnose-synth", tmp_path / f"o{m}", "--effect", "braid_friction", "--magnitude", m,
                names=("--magnitude",))
        assert not (tmp_path / f"o{m}").exists()     # the claimed folder is removed again


def _mot_pair(tmp_path):
    from mckibben_biped.gaits import opensim as osim
    src = osim.default_trial_dir()
    d = tmp_path / "trial"
    d.mkdir()
    shutil.copy(src / osim.IK_FILE, d / osim.IK_FILE)
    shutil.copy(src / osim.GRF_FILE, d / osim.GRF_FILE)
    return d / osim.IK_FILE, d / osim.GRF_FILE


def test_a_stray_grf_file_is_never_taken(tmp_path):
    ik, grf = _mot_pair(tmp_path)
    good = load_gait(str(ik))
    assert good.meta["grf_path"] == str(grf.resolve())
    (ik.parent / "aaa_grf.mot").write_text("broken\n")    # sorts first; matched the old *grf*.mot glob
    again = load_gait(str(ik))
    assert again.meta["grf_path"] == str(grf.resolve()) and again.period_s == good.period_s
    grf.rename(ik.parent / "moved.mot")
    kin = load_gait(str(ik))                                # not named, not the exact pattern: not read
    assert kin.meta["events_from"] == "kinematics" and kin.meta["grf_path"] is None
    named = load_gait(str(ik), grf=ik.parent / "moved.mot")
    assert named.meta["events_from"] == "grf" and named.period_s == good.period_s


def test_walk_records_the_grf_file_with_its_hash(capsys, tmp_path):
    ik, grf = _mot_pair(tmp_path)
    out = tmp_path / "run"
    assert cli(capsys, "walk", "--gait", ik, "--duration", 0.3, "--out", out)[0] == 0
    rec = json.loads((out / "run.json").read_text())
    assert rec["grf_path"] == str(grf.resolve())
    assert (out / rec["inputs"]["grf"]["path"]).resolve() == grf.resolve()
    from mckibben_biped.tools.io.files import sha256
    assert rec["inputs"]["grf"]["sha256"] == sha256(grf) and rec["inputs"]["gait"]["sha256"] == sha256(ik)


def test_diagnose_run_replays_the_run_folders_gait_not_the_current_folders(capsys, tmp_path, monkeypatch):
    from mckibben_biped.tools.diagnosis.robot import run_folder as robot_data
    from mckibben_biped.tools.io.files import sha256
    work = tmp_path / "work"
    work.mkdir()
    write_gait_csv(load_gait("walk"), work / "g.csv")
    monkeypatch.chdir(work)
    assert cli(capsys, "walk", "--gait", "g.csv", "--duration", 4, "--out", "run")[0] == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    write_gait_csv(load_gait("walk-slow"), elsewhere / "g.csv")   # a different g.csv in the new cwd
    monkeypatch.chdir(elsewhere)
    log = robot_data.load_log(work / "run")
    assert Path(log.cfg.gait).resolve() == (work / "g.csv").resolve()
    assert sha256(log.cfg.gait) == sha256(work / "g.csv")
    # the gait changed after the run: refused, not replayed
    write_gait_csv(load_gait("walk-fast"), work / "g.csv")
    refused(capsys, "diagnose", work / "run", names=("inputs.gait.sha256", "changed"))


# ----------------------------------------------------------------------------- physics of inputs

def _gait_csv(path: Path, edit=lambda t, q: (t, q), header=None, bom=False):
    cyc = load_gait("walk")
    write_gait_csv(cyc, path)
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    t = np.array([float(r.split(",")[0]) for r in lines[1:]])
    q = np.array([[float(c) for c in r.split(",")[1:7]] for r in lines[1:]])
    t, q = edit(t, q)
    rows = [",".join(header or head[:7])] + [",".join(repr(float(v)) for v in (ti, *qi)) for ti, qi in zip(t, q)]
    path.write_text(("\ufeff" if bom else "") + "\n".join(rows) + "\n")
    return path


def _plus(j, d):
    def f(t, q):
        q = q.copy()
        q[:, j] += d
        return t, q
    return f


@pytest.mark.parametrize("edit,names", [
    (_plus(0, 30.0), ("hip_r", "range")),
    (_plus(3, 1e6), ("hip_l", "range")),
    (_plus(1, 3.0), ("knee_r", "[-0.15, 2.15]")),
    (lambda t, q: (t, np.column_stack([q[:, :2], np.rad2deg(q[:, 2]) * 0.1, q[:, 3:]])), ("ankle_r",)),
    (lambda t, q: (t * 0.001, q), ("period", "seconds")),
    (lambda t, q: (t * 1000.0, q), ("period",)),
])
def test_gait_angles_and_period_checked_before_the_run(capsys, tmp_path, edit, names):
    g = _gait_csv(tmp_path / "g.csv", edit)
    refused(capsys, "walk", "--gait", g, "--duration", 1, names=(str(g),) + names)


def test_gait_csv_bom_stripped_duplicates_refused_inf_refused(capsys, tmp_path):
    g = _gait_csv(tmp_path / "bom.csv", bom=True)
    assert load_gait(str(g)).period_s == pytest.approx(load_gait("walk").period_s)
    d = _gait_csv(tmp_path / "dup.csv", header=["time_s", "hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "hip_r"])
    refused(capsys, "walk", "--gait", d, names=("duplicate", "hip_r"))
    txt = (tmp_path / "bom.csv").read_text().splitlines()
    txt[3] = ",".join(txt[3].split(",")[:2] + ["inf"] + txt[3].split(",")[3:])
    (tmp_path / "inf.csv").write_text("\n".join(txt) + "\n")
    refused(capsys, "walk", "--gait", tmp_path / "inf.csv", names=("knee_r", "inf", "line 4"))


def _profile(path, rows, header="time_s,stroke_m,force_N", bom=False):
    path.write_text(("\ufeff" if bom else "") + header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def _ok_rows(n=50):
    return [(i * 0.01, 0.0005 * i, 300.0 + 4000 * 0.0005 * i) for i in range(n)]


def test_dyno_profile_checks(capsys, tmp_path):
    rows = _ok_rows()
    refused(capsys, "dyno", "profile", _profile(tmp_path / "inf.csv", rows[:5] + [(0.05, 0.003, "inf")] + rows[6:]),
            names=("force_N", "inf"))
    refused(capsys, "dyno", "profile", _profile(tmp_path / "ninf.csv", rows[:5] + [(0.05, "-inf", 300)] + rows[6:]),
            names=("stroke_m", "-inf"))
    far = [(i * 0.01, 0.004 * i, 300.0) for i in range(50)]          # to 0.196 m: past the free stroke
    refused(capsys, "dyno", "profile", _profile(tmp_path / "far.csv", far), names=("stroke_m", "free stroke"))
    big = rows[:10] + [(0.1, 0.005, 1e6)] + rows[11:]
    refused(capsys, "dyno", "profile", _profile(tmp_path / "big.csv", big), names=("force_N", "capability"))
    refused(capsys, "dyno", "profile", _profile(tmp_path / "dup.csv", [(*r, r[2]) for r in rows],
                                                header="time_s,stroke_m,force_N,force_N"),
            names=("duplicate", "force_N"))
    rc, out, err = cli(capsys, "dyno", "profile", _profile(tmp_path / "bom.csv", rows, bom=True))
    assert rc == 0 and err == "", err


# ----------------------------------------------------------------------------- one error path

def _latin1(path: Path, text: str):
    path.write_bytes(text.encode("utf-8") + b"\xe9\xff\n")
    return path


def test_non_utf8_inputs_give_one_line(capsys, tmp_path):
    g = _gait_csv(tmp_path / "g.csv")
    _latin1(g, g.read_text())
    refused(capsys, "walk", "--gait", g, names=(str(g), "UTF-8"))
    p = _latin1(tmp_path / "p.csv", "time_s,stroke_m,force_N\n0,0,1\n")
    refused(capsys, "dyno", "profile", p, names=(str(p), "UTF-8"))
    spec = _latin1(tmp_path / "s.toml", "[grid]\nfibers = [1]\n# ")
    refused(capsys, "sweep", spec, names=(str(spec), "UTF-8"))
    d = _synth(tmp_path)
    trial = d / json.loads((d / "rig.json").read_text())["trials"][1]["file"]
    _latin1(trial, trial.read_text())
    refused(capsys, "diagnose", d, names=(str(trial), "UTF-8"))
    _latin1(d / "rig.json", (d / "rig.json").read_text())
    refused(capsys, "diagnose", d, names=("rig.json", "UTF-8"))


def test_sweep_spec_folder_and_huge_spec(capsys, tmp_path):
    (tmp_path / "spec.toml").mkdir()
    refused(capsys, "sweep", tmp_path / "spec.toml", names=("SPEC", "folder"))
    big = tmp_path / "big.toml"
    big.write_text("[grid]\nfibers = [1,2,3,4,5,6,7,8,9,10]\nsupply_psi = [%s]\nhysteresis_band = [%s]\n" % (
        ",".join(str(100 + i) for i in range(200)), ",".join(f"0.{i:03d}" for i in range(1, 601))))
    line = refused(capsys, "sweep", big, "--out", tmp_path / "o", names=("1200000", "--yes"))
    assert "10,000" in line
    assert not (tmp_path / "o").exists()


def test_mot_with_nan_refused(capsys, tmp_path):
    ik, grf = _mot_pair(tmp_path)
    lines = ik.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.strip().lower() == "endheader") + 5
    cells = lines[i].split()
    cells[3] = "nan"
    lines[i] = "\t".join(cells)
    ik.write_text("\n".join(lines) + "\n")
    refused(capsys, "walk", "--gait", ik, names=(str(ik), "nan"))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking
    from mckibben_biped.tools.io import run_dir as run_io
    d = tmp_path_factory.mktemp("runs") / "r"
    run_io.write_run(walking.walk(RunConfig(duration_s=4.0)), d)
    return d


def test_broken_run_folders_give_one_line(capsys, tmp_path, run_dir):
    d = tmp_path / "trunc"
    shutil.copytree(run_dir, d)
    data = (d / "timeseries.parquet").read_bytes()
    (d / "timeseries.parquet").write_bytes(data[: len(data) // 2])
    refused(capsys, "diagnose", d, names=("timeseries.parquet",))
    d = tmp_path / "ts"
    shutil.copytree(run_dir, d)
    rec = json.loads((d / "run.json").read_text())
    rec["timestep_s"] = "0.001s"
    (d / "run.json").write_text(json.dumps(rec))
    refused(capsys, "diagnose", d, names=("timestep_s", "0.001s"))
    _latin1(d / "run.json", json.dumps(rec))
    refused(capsys, "diagnose", d, names=("run.json", "UTF-8"))


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_unreadable_input(capsys, tmp_path):
    g = _gait_csv(tmp_path / "g.csv")
    g.chmod(0)
    refused(capsys, "walk", "--gait", g, names=(str(g), "permission"))


def test_unreadable_input_as_the_os_reports_it(capsys, tmp_path, monkeypatch):
    # Root reads any file whatever its mode, so the skip above always applies in CI: here the
    # OS's own answer for an unreadable file (EACCES) is given to the reader at the read itself.
    import errno
    g = _gait_csv(tmp_path / "g.csv")
    real = Path.read_bytes

    def denied(self):
        if self == g:
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real(self)
    monkeypatch.setattr(Path, "read_bytes", denied)
    refused(capsys, "walk", "--gait", g, names=(str(g), "permission"))


def test_unwritable_output_as_the_os_reports_it(capsys, tmp_path, monkeypatch):
    # The same for a folder that refuses new files: the temporary file cannot be created.
    import errno
    import tempfile
    ro = tmp_path / "ro"
    ro.mkdir()
    real = tempfile.mkstemp

    def denied(*a, **k):
        if Path(k.get("dir", "")) == ro:
            raise PermissionError(errno.EACCES, "Permission denied", str(ro))
        return real(*a, **k)
    monkeypatch.setattr(tempfile, "mkstemp", denied)
    refused(capsys, "dyno", "spring", "--json", ro / "x.json", names=("--json", "writ"))
    assert list(ro.iterdir()) == []


def test_json_outputs_are_strict(tmp_path):
    from mckibben_biped.tools.io.files import write_json
    p = write_json(tmp_path / "x.json", {"a": float("nan"), "b": [np.float64("inf"), np.int64(3)], "c": np.bool_(1)})
    assert json.loads(p.read_text(), parse_constant=lambda c: pytest.fail(c)) == {"a": None, "b": [None, 3], "c": True}


def test_negated_pressure_in_a_run_folder_flagged(capsys, tmp_path, run_dir):
    import pyarrow as pa
    import pyarrow.parquet as pq
    d = tmp_path / "neg"
    shutil.copytree(run_dir, d)
    t = pq.read_table(d / "timeseries.parquet")
    cols = {k: v.to_numpy() for k, v in zip(t.column_names, t.columns)}
    cols["knee_r.flexor.pressure_Pa"] = -cols["knee_r.flexor.pressure_Pa"]
    pq.write_table(pa.table(cols), d / "timeseries.parquet")
    refused(capsys, "diagnose", d, names=("knee_r.flexor.pressure_Pa", "negated"))
