"""Inverse-dynamics feedforward with Pinocchio's RNEA, tabulated over the gait cycle.

For each phase sample: tau = RNEA(q_ref, qd_ref, qdd_ref) - J_c^T f_c, with the base
moving at the gait's speed and no base acceleration, and f_c the ground reaction that
carries the robot's weight, on the stance foot (shared linearly over double support),
applied under the ankle. The table feeds the compiled playback; PD closes the rest.

`table()` keeps what it computed for the process (at most CACHE_MAX tables, the least
recently used let go first): every walk of the same model and gait asks for the same
table, whose 400 RNEA passes cost 10-15 ms, more than a tenth of a 10 s walk's run loop.
The key is everything the table is computed from (`table_key`): the MJCF file's bytes,
the cycle's samples, period, speed and the hip-speed ripple of its meta, the row count,
the playback speed and the two heights, each float by its bits. The tables handed out are
read-only, so that no caller can change what the next walk gets.
"""
from __future__ import annotations

import hashlib
import struct
from pathlib import Path

import numpy as np
import pinocchio as pin

from mckibben_biped.actuators.lru_store import LruStore
from mckibben_biped.gaits import JOINTS, GaitCycle

COP_AHEAD_OF_ANKLE_M = 0.03   # centre of pressure: a little ahead of the ankle, mid-heel
SOLE_BELOW_ANKLE_M = 0.06


def _stance_weights(cycle: GaitCycle, phase: np.ndarray) -> np.ndarray:
    """(n, 2) share of body weight on the right and left foot, smooth over double support."""
    ph = np.asarray(cycle.phase)
    rs = np.asarray(cycle.right_stance, dtype=float)
    right = np.interp(phase, np.append(ph, 1.0), np.append(rs, rs[0]), period=1.0)
    left = np.interp((phase + 0.5) % 1.0, np.append(ph, 1.0), np.append(rs, rs[0]), period=1.0)
    tot = right + left
    tot[tot == 0] = 1.0
    return np.stack([right / tot, left / tot], axis=1)


CACHE_MAX = 16   # tables kept per process: a few models and gaits (each about 70 KB)
_cache = LruStore()   # table_key -> the table (read-only arrays)


def _bits(*xs) -> bytes:
    """The floats' IEEE bits: 0.0 and -0.0 differ, a NaN equals itself (== would not)."""
    return struct.pack(f"<{len(xs)}d", *(float(x) for x in xs))


def table_key(mjcf_path: str, cycle: GaitCycle, n: int, speed_scale: float, hip_height_m: float,
              torso_rest_z_m: float) -> bytes:
    """A digest of every input of `table()`: whatever changes the table changes the key.

    The cycle enters through what the table reads of it (its samples, period and speed, and
    the hip-speed ripple and its phase from meta), not its name or source; the model through
    the MJCF file's bytes as they are now (Pinocchio reads the file at every computation).
    """
    h = hashlib.sha256()
    h.update(Path(mjcf_path).read_bytes())
    for arr in (cycle.phase, cycle.q_rad, cycle.right_stance):
        a = np.ascontiguousarray(arr)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    meta = cycle.meta
    h.update(_bits(cycle.period_s, cycle.speed_m_s, float(meta.get("hip_speed_ripple", 0.0)),
                   float(meta.get("hip_speed_peak_phase", 0.0)), speed_scale, hip_height_m, torso_rest_z_m))
    h.update(struct.pack("<q", int(n)))
    return h.digest()


def table(mjcf_path: str, cycle: GaitCycle, n: int, speed_scale: float, hip_height_m: float,
          torso_rest_z_m: float) -> dict:
    """Dense q, qd (per unit phase rate) and tau_ff (N m) over one cycle, JOINTS order, each
    array read-only: computed once per distinct input (table_key), then taken from the cache.
    Each call gets its own dict (of the shared read-only arrays), so a caller that replaces an
    entry changes no later walk's table. The MJCF enters the key by its own file's bytes: a
    model that includes other files (`<include>`, meshes) is keyed by its top file only, so
    after editing an included file call clear_cache()."""
    key = table_key(mjcf_path, cycle, n, speed_scale, hip_height_m, torso_rest_z_m)
    hit = _cache.get(key)
    if hit is not None:
        return dict(hit)
    tab = compute(mjcf_path, cycle, n, speed_scale, hip_height_m, torso_rest_z_m)
    for v in tab.values():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    _cache.put(key, tab, CACHE_MAX)
    return dict(tab)


def clear_cache() -> None:
    """Forget every table computed so far."""
    _cache.clear()


def compute(mjcf_path: str, cycle: GaitCycle, n: int, speed_scale: float, hip_height_m: float,
            torso_rest_z_m: float) -> dict:
    """The table, computed now (no cache): what `table()` returns, writable."""
    model = pin.buildModelFromMJCF(mjcf_path)
    data = model.createData()
    tab = cycle.table(n, speed_scale)
    q_ref, qd_ref, qdd_ref = tab["q"], tab["qd"], tab["qdd"]
    idx_q = [model.joints[model.getJointId(j)].idx_q for j in JOINTS]
    idx_v = [model.joints[model.getJointId(j)].idx_v for j in JOINTS]
    feet = [model.getFrameId(f"foot_{s}") for s in "rl"]
    weight = sum(model.inertias[i].mass for i in range(model.njoints)) * 9.81
    speed = cycle.speed_m_s * speed_scale if np.isfinite(cycle.speed_m_s) else 0.0
    shares = _stance_weights(cycle, tab["phase"])
    # a generated gait's hip speeds up and slows down within each step (gaits.generator.hip_advance)
    ripple = float(cycle.meta.get("hip_speed_ripple", 0.0))
    arg = 4.0 * np.pi * (tab["phase"] - float(cycle.meta.get("hip_speed_peak_phase", 0.0)))
    base_v = speed * (1.0 + ripple * np.cos(arg))
    base_a = -speed * ripple * 4.0 * np.pi * np.sin(arg) / tab["period_s"]
    ff = np.zeros((n, 6))
    ankle_x = np.zeros((n, 2))   # reference ankle x ahead of the hip (robot/balance.py's d_ref)
    for k in range(n):
        q = pin.neutral(model)
        v = np.zeros(model.nv)
        a = np.zeros(model.nv)
        q[1] = hip_height_m - torso_rest_z_m  # rootz slide is relative to the torso's MJCF position
        v[0] = base_v[k]
        a[0] = base_a[k]
        for j in range(6):
            q[idx_q[j]] = q_ref[k, j]
            v[idx_v[j]] = qd_ref[k, j]
            a[idx_v[j]] = qdd_ref[k, j]
        tau = pin.rnea(model, data, q, v, a).copy()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for s, fid in enumerate(feet):
            ankle_x[k, s] = data.oMf[fid].translation[0] - q[0]
        for s, fid in enumerate(feet):
            if shares[k, s] <= 0:
                continue
            # Jacobian of the contact point: the foot flat, the point below and ahead of the ankle
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            offset = np.array([COP_AHEAD_OF_ANKLE_M, 0.0, -SOLE_BELOW_ANKLE_M])
            Jp = J[:3] - pin.skew(offset) @ J[3:]
            f = np.array([0.0, 0.0, shares[k, s] * weight])
            tau -= Jp.T @ f
        ff[k] = [tau[i] for i in idx_v]
    return {"phase": tab["phase"], "q": q_ref, "qd_per_rate": qd_ref * tab["period_s"], "tau_ff": ff,
            "period_s": tab["period_s"], "ankle_x_m": ankle_x}
