"""What every recording holds alike (blueprint, geometry, styles), made once per process: each
recording holds what rerun's own save() and log() write, and without rerun's internals the
public save() writes the same blueprint."""
from __future__ import annotations

import pytest

rr = pytest.importorskip("rerun")
from rrd_files import blueprint_content, read  # noqa: E402

from mckibben_biped.robot.run import RunConfig  # noqa: E402
from mckibben_biped.tools import walking  # noqa: E402
from mckibben_biped.tools.recording import rrd as recording  # noqa: E402


def test_static_content_made_once_is_what_each_recording_holds(tmp_path):
    """The blueprint, geometry and styles are made once per process and sent to every
    recording as made: a second and a third recording in the process hold the same static
    entities and the same blueprint as a file written by rerun's own save() with the blueprint
    built for it."""
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.6))
    for name in ("first", "second", "third"):
        recording.write_rrd(res, tmp_path / f"{name}.rrd")
    ref = rr.RecordingStream(recording.APP_ID, send_properties=False)
    ref.save(tmp_path / "ref.rrd", default_blueprint=recording.blueprint("bundle"))
    ref.disconnect()
    want = blueprint_content(tmp_path / "ref.rrd")
    assert len(want) > 30 and any("display_name" in c and "joint angle right" in v for _, c, v in want)
    # the layout itself is compared: every container's contents, every view reached from the root
    assert sum(c == "ContainerBlueprint:contents" for _, c, _ in want) >= 6
    assert not any("?" in e or "?" in v for e, _, v in want)
    static = [read(tmp_path / f"{name}.rrd")[1] for name in ("first", "second", "third")]
    # the static entities as rerun's log(..., static=True) writes the same archetypes, built anew
    from mckibben_biped.tools.recording import static_content as sc
    logged = rr.RecordingStream(recording.APP_ID, send_properties=False)
    logged.save(tmp_path / "logged.rrd")
    logged.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for path, arch in [*sc._static_geometry(rr, res.robot.model), *sc._static_styles(rr, res.robot, "bundle")]:
        logged.log(path, arch, static=True)
    logged.disconnect()
    ref_static = read(tmp_path / "logged.rrd")[1]
    assert len(ref_static) > 20
    for ent, cols in ref_static.items():
        assert {c: str(v) for c, v in static[0][ent].items()} == {c: str(v) for c, v in cols.items()}, ent
    assert blueprint_content(tmp_path / "first.rrd") == want
    for name, st in zip(("second", "third"), static[1:]):
        assert blueprint_content(tmp_path / f"{name}.rrd") == want, name
        assert st.keys() == static[0].keys(), name
        for ent, cols in static[0].items():
            assert {c: str(v) for c, v in st[ent].items()} == {c: str(v) for c, v in cols.items()}, (name, ent)
    assert "/world/floor" in static[2] and "/world/robot/torso/torso_box" in static[2]


def test_the_blueprint_comparison_sees_the_layout(tmp_path):
    """Two blueprints of the same views and containers, one view placed differently: the same
    entities and components but other containers' contents, which the comparison tells apart."""
    import rerun.blueprint as rrb

    def saved(name, root):
        path = tmp_path / f"{name}.rbl"
        rrb.Blueprint(root).save(recording.APP_ID, path)
        return blueprint_content(path)
    a, b = rrb.TimeSeriesView(origin="a", name="a"), rrb.TimeSeriesView(origin="b", name="b")
    one = saved("one", rrb.Horizontal(a, rrb.Vertical(b)))
    a, b = rrb.TimeSeriesView(origin="a", name="a"), rrb.TimeSeriesView(origin="b", name="b")
    other = saved("other", rrb.Horizontal(rrb.Vertical(a), b))
    again = saved("again", rrb.Horizontal(rrb.TimeSeriesView(origin="a", name="a"),
                                          rrb.Vertical(rrb.TimeSeriesView(origin="b", name="b"))))
    assert one == again
    assert one != other
    # what a comparison without the contents (every id alike) saw: no difference
    import re

    def without_layout(content):
        return sorted((re.sub(r"#\d+", "ID", e), c, v) for e, c, v in content
                      if not c.endswith(("contents", "root_container")))
    assert without_layout(one) == without_layout(other)


def test_recording_without_rerun_internals_falls_back_to_public_save(tmp_path, monkeypatch):
    """Where rerun-sdk lacks the binding calls the cached blueprint goes through, rerun's public
    save() writes the blueprint: the file holds the same blueprint as with the cached path."""
    from mckibben_biped.tools.recording import static_content as sc
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.3))
    recording.write_rrd(res, tmp_path / "cached.rrd")
    want = blueprint_content(tmp_path / "cached.rrd")
    assert len(want) > 30
    calls = []
    import sys
    import types

    import rerun_bindings
    # a rerun_bindings without one of the calls (rerun's own modules keep the real one)
    lacking = types.ModuleType("rerun_bindings")
    lacking.__dict__.update({k: v for k, v in vars(rerun_bindings).items() if k != "memory_recording"})
    with monkeypatch.context() as mp:   # a binding missing: the cached chunks are not asked for
        mp.setitem(sys.modules, "rerun_bindings", lacking)
        mp.setattr(sc, "_blueprint_chunks", lambda a: calls.append(a))
        recording.write_rrd(res, tmp_path / "public.rrd")
    assert calls == []

    def changed(a):   # the internals there but changed (Chunk._internal gone)
        raise AttributeError("'Chunk' object has no attribute '_internal'")
    with monkeypatch.context() as mp:
        mp.setattr(sc, "_blueprint_chunks", changed)
        recording.write_rrd(res, tmp_path / "changed.rrd")
    for name in ("public", "changed"):
        assert blueprint_content(tmp_path / f"{name}.rrd") == want, name
        assert read(tmp_path / f"{name}.rrd")[1].keys() == read(tmp_path / "cached.rrd")[1].keys(), name


def test_the_blueprint_stream_is_let_go_when_a_call_after_it_fails(tmp_path, monkeypatch):
    """A binding call that fails after the blueprint stream is made (save's signature changed:
    a TypeError) leaves the file to rerun's public save(), and the stream is disconnected all the
    same: otherwise it, and its threads, lived as long as the process."""
    import sys
    import types

    import rerun_bindings
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.3))
    made, disconnected = [], []

    def new_blueprint(**kw):
        made.append(rerun_bindings.new_blueprint(**kw))
        return made[-1]

    def save(**kw):
        raise TypeError("save() got an unexpected keyword argument 'write_footer'")

    def disconnect(recording=None):
        disconnected.append(recording)
        rerun_bindings.disconnect(recording=recording)
    changed = types.ModuleType("rerun_bindings")
    changed.__dict__.update(vars(rerun_bindings))
    changed.__dict__.update(new_blueprint=new_blueprint, save=save, disconnect=disconnect)
    with monkeypatch.context() as mp:
        mp.setitem(sys.modules, "rerun_bindings", changed)
        recording.write_rrd(res, tmp_path / "public.rrd")
    assert len(made) == 1 and disconnected == made
    assert len(blueprint_content(tmp_path / "public.rrd")) > 30   # the public save() wrote the blueprint
