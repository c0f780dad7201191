"""Self-describing outputs: format versions, Parquet metadata, recording properties, and that
docs/formats.md documents every column and key the files really hold."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from mckibben_biped.actuators.units import psi_to_Pa
from mckibben_biped.robot.run import RunConfig
from mckibben_biped.tools import walking
from mckibben_biped.tools.io import run_dir as run_io
from mckibben_biped.tools.cli.main import main

DOC = Path(__file__).resolve().parents[3] / "docs" / "formats.md"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmt") / "run"
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.6))
    run_io.write_run(res, out)
    return res, out


def test_parquet_metadata_holds_the_run(run_dir):
    res, out = run_dir
    meta = run_io.read_parquet_metadata(out / "timeseries.parquet")
    assert meta["format_version"] == run_io.FORMAT_VERSION
    assert meta["run"] == json.loads((out / "run.json").read_text())
    assert meta["run"]["config"]["actuation"] == "bundle"


def test_summary_carries_its_version_and_power_columns_sum_to_it(run_dir):
    res, out = run_dir
    s = json.loads((out / "summary.json").read_text())
    assert s["format_version"] == run_io.FORMAT_VERSION
    t = pq.read_table(out / "timeseries.parquet")
    dt = json.loads((out / "run.json").read_text())["timestep_s"]
    # documented: a power column summed x dt is the ledger total (the ledger accumulates in the step)
    sup = sum(np.sum(t[c].to_numpy()) for c in t.column_names if c.count(".") == 2
              and c.endswith(".supply_power_W")) * dt
    assert sup == pytest.approx(s["supply_J"], rel=1e-9)
    assert sum(np.sum(t[f"{j}.supply_power_W"].to_numpy()) for j in s["per_joint"]) * dt == pytest.approx(
        s["supply_J"], rel=1e-9)


def test_every_column_and_key_is_documented(run_dir, tmp_path):
    res, out = run_dir
    doc = DOC.read_text()
    names = set(re.findall(r"`([^`]+)`", doc))

    def documented(col: str) -> bool:
        if col in names:
            return True
        parts = col.split(".")
        generic = {"<j>." + ".".join(parts[1:]), "<a>." + ".".join(parts[2:])} if len(parts) > 1 else set()
        return bool(generic & names)

    cols = pq.read_table(out / "timeseries.parquet").column_names
    missing = [c for c in cols if not documented(c)]
    assert not missing, f"docs/formats.md lacks columns {missing[:5]}"
    for f in ("run.json", "summary.json"):
        keys = json.loads((out / f).read_text())
        assert not [k for k in keys if k not in names and not any(n.startswith(k + ".") for n in names)], f
    assert main(["compare", "--duration", "0.4", "--json", str(tmp_path / "c.json")]) == 0
    comp = json.loads((tmp_path / "c.json").read_text())
    assert comp["format_version"] == run_io.FORMAT_VERSION
    assert not [k for k in comp if k not in names and not any(n.startswith(k + ".") for n in names)]
    from mckibben_biped.tools.sweep.engine import SCHEMA
    assert not [f.name for f in SCHEMA if f.name not in names]


def test_recording_carries_the_run_properties(tmp_path):
    from rerun.chunk import RrdReader

    from mckibben_biped.tools.recording import rrd as recording
    res = walking.walk(RunConfig(gait="walk", actuation="single", supply_Pa=psi_to_Pa(250.0), duration_s=0.3))
    path = recording.write_rrd(res, tmp_path / "r.rrd")
    props = {}
    for ch in RrdReader(str(path)).store().stream():
        if str(ch.entity_path).startswith("/__properties"):
            rb = ch.to_record_batch()
            props.update({n: rb.column(n).to_pylist()[0][0] for n in rb.schema.names if "RowId" not in n})
    assert props["RecordingInfo:name"] == "walk single 250 psi"
    assert (props["gait"], props["actuation"]) == ("walk", "single")
    assert props["supply_psi"] == pytest.approx(250.0, rel=1e-12)   # psi -> Pa -> psi
    assert props["format_version"] == run_io.FORMAT_VERSION
    assert json.loads(props["config_json"])["supply_Pa"] == psi_to_Pa(250.0)
