"""Reading recordings back for the recording tests: with rerun's own reader (rerun.chunk.RrdReader)
and rerun's own checker (`rerun rrd verify`)."""
from __future__ import annotations

import re
import subprocess
import sys
import uuid

import numpy as np
from rerun.chunk import RrdReader

LEGS = ("right", "left")


def verify(paths):
    """`rerun rrd verify` on the files: rerun's own check that it can load and interpret them
    (it fails a file without its footer)."""
    paths = [str(p) for p in paths]
    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", *paths],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{len(paths)} file" in done.stdout + done.stderr, done.stdout + done.stderr


def read(path):
    """({entity: {component: values in time order, 't': seconds}}, {entity: static components})."""
    temporal, static = {}, {}
    for ch in RrdReader(str(path)).store().stream():
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        cols = {n: (rb.column(n).cast("int64").to_pylist() if n == "sim_time" else rb.column(n).to_pylist())
                for n in rb.schema.names if n != "rerun.controls.RowId"}
        into = static if ch.is_static else temporal
        dst = into.setdefault(ent, {})
        for n, v in cols.items():
            dst.setdefault(n, []).extend(v)
    for ent, cols in temporal.items():   # chunks may come out of order: sort by time
        t = np.array(cols["sim_time"], dtype=float) / 1e9
        order = np.argsort(t, kind="stable")
        temporal[ent] = {n: [v[i] for i in order] for n, v in cols.items()}
        temporal[ent]["t"] = t[order]
    return temporal, static


def at(temporal, ent, comp, t):
    """The value of `comp` of `ent` at time t (s), which must be one of its sample times."""
    e = temporal[ent]
    i = int(np.argmin(np.abs(e["t"] - t)))
    assert abs(e["t"][i] - t) < 1e-9, (ent, t, e["t"][i])
    return np.asarray(e[comp][i], dtype=float)


def same_content(a, b):
    """Assert that files a and b hold the same entities, components, times and values; returns a's."""
    (ta, sa), (tb, sb) = read(a), read(b)
    assert set(ta) == set(tb) and set(sa) == set(sb)
    for ent, cols in tb.items():
        assert set(ta[ent]) == set(cols), ent
        for comp, v in cols.items():
            if comp != "sim_time":   # NaN (COT before 0.5 m) counts as equal
                np.testing.assert_array_equal(np.asarray(ta[ent][comp], dtype=float),
                                              np.asarray(v, dtype=float), err_msg=f"{ent} {comp}")
    return ta


_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


def blueprint_content(path):
    """The blueprint store of a file as sorted (entity, component, value) triples, every one of
    them, the containers' contents and the viewport's root container included.

    rerun draws a new id for every view and container of each blueprint it builds, so each id is
    replaced by its place in the layout: the order in which a walk from the viewport's root
    container down the containers' contents (in their order) reaches it. Two files then compare
    equal only if their layouts are the same tree of the same views; an id that the walk does not
    reach (a view or container left out of the layout) stays as '?'."""
    reader = RrdReader(str(path))
    comps = {}
    for ch in reader.stream(store=reader.blueprints()[0]):
        rb = ch.to_record_batch()
        dst = comps.setdefault(str(ch.entity_path), {})
        for n in rb.schema.names:
            if ":" in n:
                dst.setdefault(n, []).extend(rb.column(n).to_pylist())
    root_rows = comps["/viewport"].pop("ViewportBlueprint:root_container")
    root = str(uuid.UUID(bytes=bytes(root_rows[-1][0])))
    place = {}

    def walk(kind_id):   # "container/<id>" or "view/<id>"
        place.setdefault(kind_id.split("/", 1)[1], f"#{len(place)}")
        for rows in comps.get(f"/{kind_id}", {}).get("ContainerBlueprint:contents", []):
            for child in rows:
                walk(child)
    walk(f"container/{root}")

    def named(text):
        return _UUID.sub(lambda m: place.get(m.group(0), "?"), text)
    out = [("/viewport", "ViewportBlueprint:root_container", place[root])]
    for ent, cs in comps.items():
        for n, v in cs.items():
            out.append((named(ent), n, named(str(v))))
    return sorted(out)
