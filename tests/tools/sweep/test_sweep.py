"""`mckibben sweep`: local engine, resume, failed points, cluster address, bad specs."""
from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.cli import main as cli
from mckibben_biped.tools.sweep import engine as E, figures, spec as S

SPEC5 = """
[grid]
fibers = [1, 2, 4]
actuation = ["bundle", "cylinder", "single"]

[fixed]
duration = 1.0
"""


def _rows(out):
    return {r["point_id"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}


def test_local_sweep_writes_rows_and_resumes(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC5)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--workers", "2", "--out", str(out)]) == 0
    first = _rows(out)
    assert len(first) == 5     # fibers vary the bundle only: the cylinder and the single muscle run once
    assert all(r["error"] == "" for r in first.values())
    assert all(r["cot"] > 0 and r["distance_m"] > 0 and r["tracking_rms_rad"] > 0 for r in first.values())
    assert sorted((r["actuation"], r["fibers"] or 0) for r in first.values()) == [
        ("bundle", 1), ("bundle", 2), ("bundle", 4), ("cylinder", 0), ("single", 1)]
    assert (out / "cot_vs_fibers.png").stat().st_size > 0 and (out / "pareto.png").stat().st_size > 0

    # nothing left to do: no run, rows identical (wall_s and worker unchanged)
    rep = E.run_sweep(spec, out, workers=2, plots=False)
    assert (rep["skipped"], rep["ran"]) == (5, 0)
    assert _rows(out) == first

    # interruption: two part files and the consolidated table lost; only those two rerun
    lost = sorted(first)[:2]
    for pid in lost:
        (out / "parts" / f"{pid}.parquet").unlink()
    (out / "results.parquet").unlink()
    rep = E.run_sweep(spec, out, workers=1, plots=False)
    assert (rep["skipped"], rep["ran"], rep["failed"]) == (3, 2, 0)
    again = _rows(out)
    assert len(again) == 5
    for pid, r in first.items():
        if pid not in lost:
            assert again[pid] == r                    # not recomputed
        else:
            assert again[pid]["worker"] != r["worker"] or again[pid]["wall_s"] != r["wall_s"]

    # only the consolidated table survives: its rows restore the part files, nothing reruns
    for p in (out / "parts").glob("*.parquet"):
        p.unlink()
    rep = E.run_sweep(spec, out, workers=1, plots=False)
    assert (rep["skipped"], rep["ran"]) == (5, 0)
    assert _rows(out) == again


def test_fibers_vary_the_bundle_only():
    pts = S.points_from_spec({"grid": {"fibers": [1, 2, 4, 8],
                                       "actuation": ["bundle", "single", "cylinder", "cylinder_independent"]}})
    by = sorted((p["actuation"], p["fibers"] or 0) for p in pts)
    assert by == [("bundle", 1), ("bundle", 2), ("bundle", 4), ("bundle", 8), ("cylinder", 0),
                  ("cylinder_independent", 0), ("single", 1)]
    assert S.to_config(next(p for p in pts if p["actuation"] == "cylinder")).validate()


def test_failed_point_recorded_via_cluster_address(tmp_path):
    from distributed import LocalCluster
    spec = tmp_path / "f.toml"
    spec.write_text("""
[fixed]
duration = 1.0

[[points]]
fibers = 2

[[points]]
model = "no_such_robot.xml"

[[points]]
gait = "missing_gait.csv"
""")
    out = tmp_path / "out"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        rc = cli.main(["sweep", str(spec), "--address", cluster.scheduler_address, "--out", str(out)])
        assert rc == 1                                 # some points failed; the sweep still finished
        rows = list(_rows(out).values())
        assert len(rows) == 3
        ok = [r for r in rows if not r["error"]]
        bad = {r["model"] or r["gait"]: r["error"] for r in rows if r["error"]}
        assert len(ok) == 1 and ok[0]["fibers"] == 2 and ok[0]["cot"] > 0
        assert len(bad) == 2
        assert any("no_such_robot.xml" in k for k in bad) and any("missing_gait.csv" in k for k in bad)
        for k, err in bad.items():
            assert err and ("no_such_robot" in err or "missing_gait" in err), err
        # resume retries the failed points only (they fail again), the good one is kept
        rep = E.run_sweep(spec, out, address=cluster.scheduler_address, plots=False)
        assert (rep["skipped"], rep["ran"], rep["failed"]) == (1, 2, 2)
        rep = E.run_sweep(spec, out, address=cluster.scheduler_address, plots=False, retry_failed=False)
        assert (rep["skipped"], rep["ran"]) == (3, 0)


@pytest.mark.parametrize("text, field", [
    ("[grid]\nfibres = [1, 2]\n", "grid.fibres"),
    ("[fixed]\nduration = 1.0\n[[points]]\ncolour = 'red'\n", "points[0].colour"),
    ("[grids]\nfibers = [1]\n", "grids"),
    ("[grid]\nfibers = [1, 40]\n", "grid.fibers"),
    ("[grid]\nfibers = 3\n", "grid.fibers"),
    ("[grid]\nsupply_psi = ['high']\n", "grid.supply_psi"),
    ("[grid]\nactuation = ['piston']\n", "grid.actuation"),
    ("[grid]\nfibers = [1]\n[fixed]\nfibers = 2\n", "fixed.fibers"),
    ("[grid]\nfibers = [1]\n[fixed]\nduration = 0\n", "fixed.duration"),
    ("[fixed]\nmodel = 3\n[[points]]\nfibers = 2\n", "fixed.model"),
    ("[grid\n", "TOML"),
])
def test_bad_spec_is_input_error(tmp_path, text, field):
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    with pytest.raises(InputError) as ei:
        S.load_spec(spec)
    assert ei.value.field == field
    assert str(spec) in str(ei.value)
    if field.endswith(("fibres", "colour")):
        assert "gait" in ei.value.accepted and "hysteresis_band" in ei.value.accepted


def test_a_top_level_key_is_named_as_a_key(tmp_path):
    spec = tmp_path / "k.toml"
    spec.write_text("duration = -3\n[grid]\nfibers = [1, 2]\n")
    with pytest.raises(InputError) as e:
        S.load_spec(spec)
    msg = str(e.value)
    assert e.value.field == "duration" and "unknown table" not in msg
    assert "[fixed]" in msg and "top level" in msg
    spec.write_text("colour = 'red'\n[grid]\nfibers = [1, 2]\n")
    with pytest.raises(InputError) as e:
        S.load_spec(spec)
    assert "unknown key" in str(e.value) and "unknown table" not in str(e.value)


def test_bad_spec_cli_one_line(tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text("[grid]\nfibres = [1, 2]\n")
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "fibres" in err and "bad.toml" in err
    assert not (tmp_path / "o").exists()


def test_point_id_stable_and_input_sensitive():
    a = S.points_from_spec({"grid": {"fibers": [2]}, "fixed": {"supply_psi": 300}})[0]
    b = S.points_from_spec({"points": [{"fibers": 2, "supply_psi": 300.0}]})[0]
    assert S.point_id(a) == S.point_id(b) == S.point_id(dict(a))
    c = S.points_from_spec({"points": [{"fibers": 3}]})[0]
    assert S.point_id(c) != S.point_id(a)
    assert figures.pareto_front([1, 2, 3, 0.5], [3, 1, 2, 5]) == [3, 0, 1]
