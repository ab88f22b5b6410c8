"""``musclefinger info``: a model's joints, dimensions, mass, frames and muscles.

``musclefinger info MODEL`` prints a summary of a URDF file, a bundled model or a robot
name (``--json``: one JSON object, :meth:`musclefinger.Model.summary` with the muscles at
the neutral posture and, where the muscle set has them, its passive joint properties as
``passive``: the ``[[passive]]`` tables).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable

from ..fileio import to_jsonable
from ..model import load_model
from ..muscles import default_muscle_file, load_muscles

__all__ = ["add_parser"]

Command = Callable[[argparse.Namespace], int]


def add_parser(sub: argparse._SubParsersAction) -> Command:
    """Add the ``info`` sub-command; returns its runner."""
    p = sub.add_parser("info", help="summarise a model: joints, dimensions, mass, frames, muscles")
    p.add_argument("model", help="a URDF file, a bundled name (finger, arm) or a robot name")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--muscles", metavar="FILE", default=None,
                   help="a muscle-set file (bundled models use their own by default)")
    p.add_argument("--no-fuse", action="store_true", help="do not fuse ball-joint triples")
    p.add_argument("--free-flyer", action="store_true", help="add a free-flyer root joint")
    p.add_argument("--no-check-inertia", action="store_true",
                   help="accept link inertias that are not positive semi-definite (warning)")
    return _run


def _run(args: argparse.Namespace) -> int:
    model = load_model(args.model, fuse_ball_joints=not args.no_fuse, free_flyer=args.free_flyer,
                       check_inertia=not args.no_check_inertia)
    info = model.summary()
    muscles, passive = _muscle_summary(model, args.muscles)
    if muscles is not None:
        info["muscles"] = muscles
    if passive:
        info["passive"] = passive
    if args.json:  # strict JSON: a non-finite number is written as null, never Infinity

        print(json.dumps(to_jsonable(info), indent=2, allow_nan=False))
        return 0
    print(f"model {info['name']}  ({info['source']})")
    print(f"  nq = {info['nq']}, nv = {info['nv']}, mass = {info['mass_kg']:.6g} kg")
    for b in info["fused_ball_joints"]:
        print(f"  ball joint {b['name']!r} fused from {', '.join(b['from'])}")
    print("  joints:")
    for j in info["joints"]:
        print(f"    {j['name']:<24} {j['type']}")
    print("  frames:")
    for f in info["frames"]:
        print(f"    {f['name']:<24} {f['type']:<12} on joint {f['parent_joint']}")
    if info.get("fingertip_frame"):
        print(f"  fingertip frame: {info['fingertip_frame']}")
    if muscles:
        print("  muscles (at the neutral posture; moment arms positive for flexion):")
        for m in muscles:
            arms = ", ".join(
                f"{j}: " + "/".join(f"{1e3 * a + 0.0:.2f}" for a in v)
                for j, v in m["moment_arms_m"].items()
            )
            print(f"    {m['name']:<8} l_MTC = {1e3 * m['length_m']:.2f} mm; "
                  f"moment arms [mm] {arms}")
    if passive:
        print("  passive joint properties (lower limit moment [N m], width [rad] / upper "
              "ones, damping [N m s/rad]):")
        for d in passive:
            upper = (f" / {d.get('upper_limit_moment_nm', d['limit_moment_nm']):g}, "
                     f"{d.get('upper_width_rad', d['width_rad']):g}")
            print(f"    {d['joint']}.{d['dof']:<10} range [{d['lower_rad']:g}, "
                  f"{d['upper_rad']:g}] rad, {d['limit_moment_nm']:g}, {d['width_rad']:g}"
                  f"{upper}, {d['damping_nm_s_rad']:g}")
    return 0


def _muscle_summary(model, muscles_file: str | None) -> tuple[list[dict] | None, list]:
    """The muscles at the neutral posture (None when the model has no muscle set) and the
    set's passive joint properties (a list of tables, empty without)."""
    source = muscles_file or default_muscle_file(model)
    if source is None:
        return None, []
    mset = load_muscles(model, source)
    passive = mset.passive.as_tables() if mset.passive is not None else []
    return muscle_table(mset, model.neutral()), passive


def muscle_table(mset, q) -> list[dict]:
    """Per muscle at ``q``: its model, l_MTC, path and tendon lengths [m], ``l_m`` (eq. 20:
    the unit's length at a slack SEC and an optimal CC) [m], F_im [N] and the moment arms
    by joint [m]."""
    arms = mset.moment_arms(q)
    lengths = mset.lengths(q)
    paths = mset.path_lengths(q)
    slices = mset.model.joint_tangent_slices()
    return [{"name": m.name, "role": m.role, "muscle_model": m.hill.model,
             "length_m": float(lengths[k]), "path_length_m": float(paths[k]),
             "tendon_length_m": m.tendon_length_m, "optimal_length_m": m.hill.l_m_m,
             "max_isometric_force_n": m.hill.f_im_n,
             "moment_arms_m": {j: [float(x) for x in arms[k, s]] for j, s in slices.items()}}
            for k, m in enumerate(mset.muscles)]
