"""A still picture of a recording's content at one time, drawn with matplotlib (not a
viewer screenshot: the rerun viewer cannot run headless here). docs/recording_screenshot.png
is made with it."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mckibben_biped.actuators.units import Pa_to_psi
from mckibben_biped.robot import results
from mckibben_biped.robot.run import RunResult, is_cylinder
from mckibben_biped.tools.recording import content as D


def snapshot_png(res: RunResult, t_s: float, path) -> Path:
    """A matplotlib rendering of the recording's content at t_s (not a viewer screenshot):
    side view of the robot with muscles coloured by pressure and GRF arrows, plus joint
    angles, pressures and the cumulative ledger with a cursor at t_s."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mckibben_biped.tools.io.files import save_figure

    lg = res.log
    k = int(np.clip(np.searchsorted(results.time_s(lg), t_s), 0, len(lg) - 1))
    rows = slice(k, k + 1)
    xpos, _, xmat = D.fk(res, rows)
    m = res.robot.model
    p_max = res.config.supply_Pa
    fig = plt.figure(figsize=(13, 6.5))
    ax = fig.add_axes([0.03, 0.08, 0.42, 0.85])
    x0 = xpos[0, 1, 0]
    ax.fill_between([x0 - 1, x0 + 1], -0.05, 0, color="0.8")
    for b in range(1, m.nbody):
        for g in np.where(m.geom_bodyid == b)[0]:
            R, c = xmat[0, b], xpos[0, b]
            col = m.geom_rgba[g][:3] * (0.75 if mujoco.mj_id2name(m, 1, b).endswith("_l") else 1.0)
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                h = m.geom_size[g]
                corners = np.array([[-h[0], 0, -h[2]], [h[0], 0, -h[2]], [h[0], 0, h[2]], [-h[0], 0, h[2]]])
                gm = np.empty(9)
                mujoco.mju_quat2Mat(gm, m.geom_quat[g])
                w = c + (m.geom_pos[g] + corners @ gm.reshape(3, 3).T) @ R.T
                ax.fill(w[:, 0], w[:, 2], color=col, alpha=0.6, zorder=2)
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                gm = np.empty(9)
                mujoco.mju_quat2Mat(gm, m.geom_quat[g])
                axis = gm.reshape(3, 3)[:, 2] * m.geom_size[g][1]
                e = np.array([m.geom_pos[g] - axis, m.geom_pos[g] + axis]) @ R.T + c
                ax.plot(e[:, 0], e[:, 2], color=col, lw=m.geom_size[g][0] * 400, solid_capstyle="round",
                        alpha=0.7, zorder=2)
    if not is_cylinder(res.config.actuation):
        pts = D.muscle_points(res, xpos, xmat)
        pk = results.pressures_Pa(lg[k:k + 1], res.robot, res.config.actuation)[0]
        for i, p in enumerate(pk):
            c = D.pressure_colors(np.array([p]), p_max)[0, :3] / 255
            e = pts[0, i]
            ax.plot(e[:, 0], e[:, 2], color=c, lw=3, zorder=3)
    force, point = D.grf(res, rows)
    for i in range(2):
        if np.isfinite(point[0, i, 0]):
            f = force[0, i] * D.GRF_SCALE_M_PER_N
            ax.arrow(point[0, i, 0], point[0, i, 2], f[0], f[2], color="tab:green", width=0.008, zorder=4)
    ax.set_aspect("equal")
    ax.set_xlim(x0 - 0.6, x0 + 0.6)
    ax.set_ylim(-0.1, 1.4)
    ax.set_title(f"world (side view) at t = {results.time_s(lg)[k]:.2f} s; muscles 0 (blue) to "
                 f"{Pa_to_psi(res.config.supply_Pa):.0f} psi (red), GRF green")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    cols = results.timeseries(res)
    tt = cols["time_s"]
    axes = [fig.add_axes([0.52, 0.70 - 0.31 * i, 0.45, 0.25]) for i in range(3)]
    for jn in ("hip_r", "knee_r", "ankle_r"):
        ln, = axes[0].plot(tt, cols[f"{jn}.angle_rad"], label=jn)
        axes[0].plot(tt, cols[f"{jn}.ref_angle_rad"], "--", color=ln.get_color(), lw=0.8)
    axes[0].set_ylabel("joints/*/angle (rad)")
    labels = results.actuator_labels(res)
    pressures = results.pressures_Pa(lg, res.robot, res.config.actuation)
    for i, (_, name) in enumerate(labels[:6]):
        axes[1].plot(tt, pressures[:, i] / 1e6, label=name, lw=0.8)
    axes[1].set_ylabel("pressure (MPa)")
    for kk, v in D.ledger_series(res).items():
        axes[2].plot(tt, v, label=kk)
    axes[2].set_ylabel("ledger (J)")
    axes[2].set_xlabel("sim_time (s)")
    for a in axes:
        a.axvline(results.time_s(lg)[k], color="k", lw=0.8)
        a.legend(fontsize=7, loc="upper left", ncol=3)
    save_figure(fig, path)
    return Path(path)
