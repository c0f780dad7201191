"""The robot blind benchmark's cases: what each withholds, and the "real" run folder made from it.

The generator has model forms of its own: it writes a modified MJCF with MjSpec
(joint frictionloss / damping, body masses, foot contact solref / friction) and passes it
as RunConfig.model, or sets RunConfig's effect fields (supply droop, line
compliance, a joint's encoder backlash) or the supply pressure. It then adds sensor noise to the log itself (not to
the simulation): encoders 1e-4 rad, joint rates 1e-2 rad/s, pressures 0.5 % of the supply,
flows 1e-6 m^3/s, supply power p_s * 1.4e-6 W per joint, foot forces 5 N, torso x 1 mm.
truth_as_candidate reads a case's truth in the candidates' terms, for the scores after the
blind diagnosis (blind_benchmark.truth_ceiling).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from mckibben_biped.gaits import JOINTS

NOISE = {"angle_rad": 1e-4, "velocity_rad_s": 1e-2, "pressure_frac_supply": 0.005, "flow_m3_s": 1e-6,
         "force_N": 5.0, "x_m": 1e-3}


def _mjcf(base, out, joint=None, friction=None, damping=None, body=None, mass_scale=None, solref=None, mu=None,
          spring=None, shorten=None, foot=None):
    """The generator's own MjSpec edit (not the diagnosis' Effect.apply).

    Effects outside the candidate list: spring = (joint, N m/rad) a return spring about the
    joint's zero; shorten = (segment, m) a shank or thigh shorter by that much (its child body,
    capsule and lower sites move up; mass unchanged); foot = (side, factor) the sole's length
    scaled by factor with the toe kept (the heel moves), then optionally the whole sole shifted
    by foot[2] m along the foot (contact geometry, not mass: the foot's inertial is explicit)."""
    spec = mujoco.MjSpec.from_file(str(base))
    if spring is not None:
        js = spec.joint(spring[0])
        st = np.zeros(np.size(js.stiffness))
        st[0] = spring[1]
        js.stiffness = st if np.size(js.stiffness) > 1 else float(spring[1])
        js.springref = 0.0
    if shorten is not None:
        seg, dl = shorten
        b = spec.body(seg)
        for child in b.bodies:
            child.pos = np.asarray(child.pos) + np.array([0.0, 0.0, dl])
        g = spec.geom(f"{seg}_geom")
        ft = np.asarray(g.fromto, dtype=float).copy()
        ft[5] += dl
        g.fromto = ft
        for site in b.sites:
            if site.pos[2] < -0.2:
                site.pos = np.asarray(site.pos) + np.array([0.0, 0.0, dl])
    if foot is not None:
        side, k = foot[0], foot[1]
        shift = foot[2] if len(foot) > 2 else 0.0
        g = spec.geom(f"foot_{side}_geom")
        size = np.asarray(g.size, dtype=float).copy()
        pos = np.asarray(g.pos, dtype=float).copy()
        dx = size[0] * (k - 1.0)
        size[0] *= k
        pos[0] -= dx          # the toe stays, the heel reaches further back (or less far)
        pos[0] += shift       # the whole sole moved along the foot (+ = towards the toe)
        g.size, g.pos = size, pos
    if joint is not None:
        j = spec.joint(joint)
        if friction is not None:
            j.frictionloss = friction
        if damping is not None:
            j.damping = [damping, 0.0, 0.0]
    if body is not None:
        b = spec.body(body)
        b.mass = b.mass * mass_scale
        b.inertia = np.asarray(b.inertia) * mass_scale
    if solref is not None or mu is not None:
        for g in ("foot_r_geom", "foot_l_geom", "floor"):
            gg = spec.geom(g)
            if solref is not None and g != "floor":
                gg.solref = [solref, gg.solref[1]]
            if mu is not None:
                gg.friction = [mu, gg.friction[1], gg.friction[2]]
    Path(out).write_text(spec.to_xml())
    return str(out)


def add_noise(cols: dict, supply_Pa: float, rng) -> dict:
    out = {}
    for k, v in cols.items():
        v = np.asarray(v, dtype=float)
        if k.endswith(".angle_rad"):
            s = NOISE["angle_rad"]
        elif k.endswith("velocity_rad_s"):
            s = NOISE["velocity_rad_s"]
        elif k.endswith(".pressure_Pa"):
            s = NOISE["pressure_frac_supply"] * supply_Pa
        elif k.endswith(".flow_m3_s"):
            s = NOISE["flow_m3_s"]
        elif k.endswith("supply_power_W"):
            s = supply_Pa * NOISE["flow_m3_s"] * math.sqrt(2.0)
        elif k.endswith("normal_force_N"):
            s = NOISE["force_N"]
        elif k == "torso.x_m":
            s = NOISE["x_m"]
        else:
            s = 0.0
        out[k] = v + rng.normal(0.0, s, v.size) if s > 0 else v.copy()
    return out


def cases(small: bool, seeds: int = 1, outside: bool = True, outside_seeds: int | None = None,
          in_library: bool = True) -> list:
    """(truth, generator kwargs) for each blind case; `outside`: add, per seed (or per
    `outside_seeds`), a joint spring, a shorter shank and a changed sole (longer, shorter or
    moved): effects outside the candidate list, drawn from their own random stream."""
    small_set = [
        ({"effect": "none", "joint": None}, {}),
        ({"effect": "joint_friction", "joint": "knee_r"}, {"joint": "knee_r", "friction": 3.0, "damping": 2.0}),
        ({"effect": "joint_friction", "joint": "ankle_l"}, {"joint": "ankle_l", "friction": 1.5}),
        ({"effect": "mass_error", "joint": None, "segment": "shank_l"}, {"body": "shank_l", "mass_scale": 1.4}),
        ({"effect": "ground_compliance", "joint": None}, {"solref": 0.02, "mu": 0.6}),
        # 4e9 (and 2.5e9, 3e9) fell within 3 s on the generated gait with the pendulum hip speed
        ({"effect": "supply_pressure_droop", "joint": None}, {"droop": 1.5e9}),
        ({"effect": "line_compliance", "joint": None}, {"line_c": 2e-11}),
        ({"effect": "joint_backlash", "joint": "hip_l"}, {"backlash": ("hip_l", 0.03)}),
    ]
    if small:
        return small_set
    rng = np.random.default_rng(7)
    rng_o = np.random.default_rng(11)    # its own stream: the in-list cases keep their values
    out = []
    for s in range(seeds if in_library else 0):
        out.append(({"effect": "none", "joint": None}, {"noise_seed": 100 + s}))
        for jn in JOINTS:
            out.append(({"effect": "joint_friction", "joint": jn},
                        {"joint": jn, "friction": float(rng.uniform(1.0, 4.0)), "damping": float(rng.uniform(0.5, 3.0))}))
        for seg in ("thigh_r", "shank_l", "torso"):
            out.append(({"effect": "mass_error", "joint": None, "segment": seg},
                        {"body": seg, "mass_scale": float(rng.choice([0.75, 1.35]))}))
        out.append(({"effect": "ground_compliance", "joint": None},
                    {"solref": float(rng.uniform(0.012, 0.03)), "mu": float(rng.uniform(0.5, 0.8))}))
        out.append(({"effect": "supply_pressure_droop", "joint": None}, {"droop": float(rng.uniform(2e9, 4.5e9))}))
        out.append(({"effect": "line_compliance", "joint": None}, {"line_c": float(rng.uniform(1e-11, 4e-11))}))
        out.append(({"effect": "calibration_only", "joint": None}, {"supply_scale": float(rng.choice([0.92, 1.08]))}))
        for jn in rng.choice(JOINTS, 2, replace=False):
            out.append(({"effect": "joint_backlash", "joint": str(jn)},
                        {"backlash": (str(jn), float(rng.uniform(0.015, 0.04)))}))
    for _s in range(outside_seeds if outside_seeds is not None else seeds if outside else 0):
        # effects outside the candidate list: the right verdict is unexplained, localised; and a
        # no-effect control of its own noise draw beside them
        out.append(({"effect": "none", "joint": None, "class": "none"}, {"noise_seed": 200 + _s}))
        jn = str(rng_o.choice(["knee_r", "knee_l", "hip_r", "hip_l"]))
        out.append(({"effect": "unexplained", "joint": jn, "class": "joint_spring"},
                    {"spring": (jn, float(rng_o.uniform(25.0, 50.0)))}))
        seg = str(rng_o.choice(["shank_r", "shank_l"]))
        out.append(({"effect": "unexplained", "joint": None, "segment": seg, "class": "link_length"},
                    {"shorten": (seg, float(rng_o.uniform(0.02, 0.04)))}))
        side = str(rng_o.choice(["r", "l"]))
        form = str(rng_o.choice(["longer", "shorter", "offset"]))
        foot = {"longer": (side, float(rng_o.uniform(1.25, 1.45))),
                "shorter": (side, float(rng_o.uniform(0.75, 0.85))),
                "offset": (side, 1.0, float(rng_o.choice([-1.0, 1.0]) * rng_o.uniform(0.02, 0.04)))}[form]
        out.append(({"effect": "unexplained", "joint": None, "segment": f"foot_{side}", "class": "foot_geometry"},
                    {"foot": foot}))
    return out


def make_real_run(out_dir, truth_kw: dict, duration_s: float, noise_seed: int = 0, base_cfg=None) -> Path:
    """Generate one "real" run folder: modified model or effect fields, then a noisy log."""
    from mckibben_biped.robot import model as robot_model
    from mckibben_biped.robot.run import RunConfig
    from mckibben_biped.tools import walking
    from mckibben_biped.tools.io import run_dir as run_io
    from mckibben_biped.tools.io.files import write_json

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = base_cfg or RunConfig(duration_s=duration_s)
    kw = dict(truth_kw)
    kw.pop("noise_seed", None)
    model = None
    if any(k in kw for k in ("joint", "body", "solref", "mu", "spring", "shorten", "foot")):
        model = _mjcf(robot_model.default_model_path(), out_dir / "modified.xml",
                      **{k: kw[k] for k in ("joint", "friction", "damping", "body", "mass_scale", "solref", "mu",
                                            "spring", "shorten", "foot") if k in kw})
    backlash = [0.0] * len(JOINTS)
    if "backlash" in kw:
        backlash[JOINTS.index(kw["backlash"][0])] = kw["backlash"][1]
    cfg = dataclasses.replace(cfg, model=model, supply_droop_Pa_s_m3=kw.get("droop", 0.0),
                              line_compliance_m3_Pa=kw.get("line_c", 0.0), joint_backlash_rad=tuple(backlash),
                              supply_Pa=cfg.supply_Pa * kw.get("supply_scale", 1.0))
    # a fresh Runner for a modified file: the walking cache is keyed by path and reused otherwise
    res = walking.walk(cfg)
    run_io.write_run(res, out_dir)
    if "supply_scale" in kw:   # a supply-pressure error: the log records the nominal (believed) supply
        import json
        rj = out_dir / "run.json"
        rec = json.loads(rj.read_text())
        rec["config"]["supply_Pa"] = (base_cfg or RunConfig()).supply_Pa
        write_json(rj, rec)
    if model is not None:
        walking._RUNNERS.pop((str(model), cfg.compiled), None)
    # add the sensor noise to the log itself
    import pyarrow as pa
    import pyarrow.parquet as pq
    from mckibben_biped.tools.io.files import atomic_path
    cols = run_io.read_run(out_dir)[1]
    noisy = add_noise(cols, RunConfig().supply_Pa, np.random.default_rng(truth_kw.get("noise_seed", noise_seed)))
    with atomic_path(out_dir / "timeseries.parquet") as tmp:
        pq.write_table(pa.table({k: pa.array(v) for k, v in noisy.items()}), tmp)
    return out_dir


def truth_as_candidate(truth: dict, kw: dict):
    """(effect id, target, parameter values) of an in-library case's generated effect, in the
    candidate's terms; None for no effect and the classes outside the list. Used after the blind
    diagnosis only, to measure what the held-out score can give (truth_ceiling)."""
    e = truth.get("effect")
    if e == "joint_friction":
        return e, kw["joint"], {"frictionloss_Nm": kw.get("friction", 0.0), "damping_Nms": kw.get("damping", 0.5)}
    if e == "mass_error":
        return e, kw["body"], {"mass_scale": kw["mass_scale"]}
    if e == "ground_compliance":
        return e, None, {"timeconst_s": kw["solref"], "friction": kw["mu"]}
    if e == "supply_pressure_droop":
        return e, None, {"droop_Pa_s_m3": kw["droop"]}
    if e == "line_compliance":
        return e, None, {"compliance_m3_Pa": kw["line_c"]}
    if e == "calibration_only":
        return e, None, {"supply_offset_frac": kw["supply_scale"] - 1.0}
    if e == "joint_backlash":
        return e, kw["backlash"][0], {"backlash_rad": kw["backlash"][1]}
    return None
