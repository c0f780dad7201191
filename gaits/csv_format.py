"""The project's gait CSV format.

One header row, then one row per sample, comma-separated:

    time_s,hip_r,knee_r,ankle_r,hip_l,knee_l,ankle_l[,right_stance][,speed_m_s][,...]

- Angles in rad, robot signs (gaits.reference). Time in s, strictly increasing.
- The rows span exactly one cycle and the first row is a right heel strike
  (phase 0). Two layouts are accepted:
    closed: the last row repeats the first row's angles (within 1e-5 rad);
            the period is t_last - t_first and the last row is dropped;
    open:   the last row is the sample before the wrap; the period is
            t_last - t_first plus one mean sample interval.
  write_gait_csv writes the closed layout, so a round trip is exact.
- Optional `right_stance` (0/1): where the right foot is on the ground;
  without it the first 60% of the cycle is taken as stance.
- Optional `speed_m_s` (one value repeated on every row): the forward speed
  the gait should produce; without it speed_m_s and step_length_m are NaN.
- Any other column is ignored; a column named twice is refused. No comment lines.
- A UTF-8 byte-order mark is ignored. NaN and Inf are refused alike.
- The period must lie in gaits.checks.PERIOD_RANGE_S, the speed in (0, 3] m/s, and the
  angles within the model's joint ranges (checked when the gait meets a model).
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.io.files import csv_table, finite_column, read_text, write_text
from .checks import check_cycle
from .reference import JOINTS, GaitCycle

CLOSED_TOL_RAD = 1e-5
MIN_ROWS = 4
DEFAULT_DUTY = 0.6


def _floats(rows, idx, field, src):
    """A column's floats (row 1 is the header); NaN and Inf refused alike, with the line."""
    return finite_column([row[idx] if idx < len(row) else "" for row in rows], field, src, row0=2)


def read_gait_csv(path) -> GaitCycle:
    path = Path(path)
    src = str(path)
    # one reader hygiene for every table: BOM stripped, decoding and permission errors named,
    # duplicate columns refused (tools/fileio)
    header, data = csv_table(read_text(path, "path", "a readable UTF-8 gait CSV file"), src)
    if not header:
        raise InputError("header", "empty file", "a header row: time_s," + ",".join(JOINTS), source=src)
    for col in ("time_s",) + JOINTS:
        if col not in header:
            raise InputError(col, "missing", "a column named " + col + " (header: time_s," + ",".join(JOINTS) + ")",
                             source=src)
    if len(data) < MIN_ROWS:
        raise InputError("rows", len(data), f">= {MIN_ROWS} data rows spanning one cycle", source=src)

    t = _floats(data, header.index("time_s"), "time_s", src)
    q = np.column_stack([_floats(data, header.index(j), j, src) for j in JOINTS])
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise InputError("time_s", float(t[i + 1]), f"strictly increasing times (> {t[i]} s)", source=src,
                         hint=f"line {i + 3}")
    for k, j in enumerate(JOINTS):
        span = float(np.ptp(q[:, k]))
        if span > 2 * math.pi:
            raise InputError(j, f"range {span:.2f}", "angles in rad spanning < 2*pi", source=src,
                             hint="looks like degrees; convert with numpy.deg2rad")

    stance = None
    if "right_stance" in header:
        s = _floats(data, header.index("right_stance"), "right_stance", src)
        if not np.all((s == 0) | (s == 1)):
            raise InputError("right_stance", sorted(set(s.tolist()))[:4], "0 or 1", source=src)
        stance = s.astype(bool)
    speed = math.nan
    if "speed_m_s" in header:
        sp = _floats(data, header.index("speed_m_s"), "speed_m_s", src)
        if np.ptp(sp) != 0 or not sp[0] > 0:
            raise InputError("speed_m_s", sp[0], "one value > 0 m/s repeated on every row", source=src)
        speed = float(sp[0])

    if np.all(np.abs(q[-1] - q[0]) <= CLOSED_TOL_RAD):  # closed layout
        period = float(t[-1] - t[0])
        t, q = t[:-1], q[:-1]
        stance = None if stance is None else stance[:-1]
    else:                                              # open layout
        period = float(t[-1] - t[0]) * len(t) / (len(t) - 1)
    if len(t) < MIN_ROWS:
        raise InputError("rows", len(t), f">= {MIN_ROWS} distinct samples per cycle", source=src)
    phase = (t - t[0]) / period
    if stance is None:
        stance = phase < DEFAULT_DUTY
    return check_cycle(GaitCycle(name=path.stem, source=src, period_s=period, speed_m_s=speed,
                                 step_length_m=speed * period / 2.0, phase=phase, q_rad=q, right_stance=stance,
                                 meta={"csv_layout": "closed" if len(t) < len(data) else "open"}), src)


def write_gait_csv(cycle: GaitCycle, path) -> Path:
    """Write `cycle` in the closed layout, atomically (temp file, then rename)."""
    path = Path(path)
    t = np.append(cycle.phase, 1.0) * cycle.period_s
    q = np.vstack([cycle.q_rad, cycle.q_rad[:1]])
    stance = np.append(cycle.right_stance, cycle.right_stance[0]).astype(int)
    cols = ["time_s", *JOINTS, "right_stance"]
    with_speed = math.isfinite(cycle.speed_m_s)
    if with_speed:
        cols.append("speed_m_s")
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(cols)
    for i in range(len(t)):
        # repr-precision floats: reading back gives the same doubles.
        row = [repr(float(t[i]))] + [repr(float(v)) for v in q[i]] + [int(stance[i])]
        if with_speed:
            row.append(repr(cycle.speed_m_s))
        w.writerow(row)
    return write_text(path, buf.getvalue())
