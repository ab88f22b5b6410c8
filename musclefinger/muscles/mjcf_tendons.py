"""MuJoCo spatial tendons and muscle actuators as musclefinger muscles.

Each spatial tendon of an MJCF model becomes one :class:`~musclefinger.Muscle` whose path
is the tendon's elements in order: a site is a :class:`PathPoint` at the site's frame, a
wrapping sphere or cylinder a conditional :class:`WrapSurface` (with its side site), a
``<pulley divisor>`` a :class:`Pulley`. Lengths and moment arms then equal MuJoCo's
``ten_length`` and ``-ten_J`` (the tests compare them).

Hill [CC] parameters from MuJoCo's muscle model
-----------------------------------------------
MuJoCo's muscle (``<muscle>``, or ``<general>`` with muscle gain and bias) has a rigid
tendon of length ``LT``, a fibre of optimal length ``L0``, peak force ``F0`` and
normalised curves. From its parameters (``gainprm``):

* ``L0 = (lengthrange[1] - lengthrange[0]) / (range[1] - range[0])`` and
  ``LT = lengthrange[0] - range[0] L0`` (as MuJoCo's compiler does);
* ``F0 = force``, or, where ``force < 0``, MuJoCo's ``scale / acc0`` (a normalisation by
  the actuator's acceleration at ``qpos0``, not an anatomical force: **flagged**);
* the Hill unit sees ``l_MTC = path - LT`` (``tendon_length_m = LT``) and its
  ``l_m = L0`` (no SEC slack beyond the rigid tendon); a negative LT (MuJoCo allows it:
  an offset of the fibre length) is folded into ``l_m = L0 + LT`` with no tendon, which
  gives the same ``l_MTC - l_m = path - LT - L0`` (**flagged**);
* force-length corners ``l1 = (lmin - 1) L0`` and ``l4 = (lmax - 1) L0``, with ``l2``,
  ``l3`` and ``fc`` in Table 1's proportions (``l2/l1``, ``l3/l4``);
* ``v_max = -vmax L0``; the Hill hyperbola's curvature and the eccentric branch are Table
  1's (MuJoCo's ``fvmax`` is not mapped: **flagged**);
* SEC and PEC are Table 1's scaled: forces by ``F0 / 11.2 N``, lengths by
  ``L0 / 44.8 mm`` (Table 1's ``l_m``); MuJoCo's passive curve (``fpmax``) is not
  mapped (**flagged**);
* ``pcsa = F0 / 0.25 MPa`` (the package's stated specific tension): the MJCF has no
  PCSA (**flagged**); activation dynamics stay Table 1's (MuJoCo's ``timeconst`` is
  reported, not mapped).

A ``lengthrange`` of ``0 0`` (not given in the file; MuJoCo would compute it at compile
time by simulation) is estimated here as the range of the path length over seeded random
postures within the joint ranges (**flagged**). Every flag is written into the muscle's
``description``. A tendon no muscle drives is imported with Table 1's parameters, role
``"tendon"``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import MJCFParseError
from .hill import HillParameters
from .path import Muscle, MuscleSet, PathPoint, Pulley
from .wrapping import WrapSurface

__all__ = ["mjcf_muscles", "hill_from_mujoco"]

#: Table 1's l_m [m] and F_im [N] (Maas et al. 2011), the scales of the mapping.
_TABLE1 = HillParameters()
#: specific tension assumed for the PCSA [Pa] (as HillParameters documents)
SPECIFIC_TENSION_PA = 0.25e6


def hill_from_mujoco(act, lengthrange_m: tuple[float, float], f0_n: float
                     ) -> tuple[HillParameters, float, float]:
    """Hill [CC] parameters, tendon length LT [m] and L0 [m] from a MuJoCo muscle."""
    r0, r1 = act.range
    l0 = (lengthrange_m[1] - lengthrange_m[0]) / (r1 - r0)
    lt = lengthrange_m[0] - r0 * l0
    t = _TABLE1
    s_len = l0 / t.l_m_m
    s_f = f0_n / t.f_im_n
    l1 = (act.lmin - 1.0) * l0
    l4 = (act.lmax - 1.0) * l0
    hill = t.replace(
        l1_m=l1, l2_m=l1 * t.l2_m / t.l1_m, l3_m=l4 * t.l3_m / t.l4_m, l4_m=l4,
        v_max_m_s=-act.vmax * l0, k1_n=t.k1_n * s_f, k2_per_m=t.k2_per_m / s_len,
        f1_n=t.f1_n * s_f, dl_sec1_m=t.dl_sec1_m * s_len, l_m_m=l0, f_im_n=f0_n,
        l_mslack_m=l0, pcsa_m2=f0_n / SPECIFIC_TENSION_PA)
    return hill, lt, l0


def _acc0(mset: MuscleSet, k: int) -> float:
    """MuJoCo's acc0 of a tendon actuator: |M(q0)^-1 J^T| at the neutral posture."""
    model = mset.model
    q = model.neutral()
    jac = mset.length_jacobian(q)[k]
    mass = pin.crba(model.pin, model.create_data(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    return float(np.linalg.norm(np.linalg.solve(mass, jac)))


def _length_ranges(mset: MuscleSet, seed: int = 0, n: int = 400) -> np.ndarray:
    """(n_muscles, 2) min and max path length [m] over n seeded postures in the ranges."""
    model = mset.model
    lo, hi = model.pin.lowerPositionLimit, model.pin.upperPositionLimit
    ok = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1e3)
    rng = np.random.default_rng(seed)
    vals = []
    for _ in range(n):
        q = model.neutral()
        q[ok] = rng.uniform(lo[ok], hi[ok])
        vals.append(mset.path_lengths(q))
    vals = np.array(vals)
    return np.column_stack([vals.min(axis=0), vals.max(axis=0)])


def _path(doc, tendon) -> tuple:
    pts = []
    for e in tendon.elements:
        if e.kind == "site":
            pts.append(PathPoint(e.name, (0.0, 0.0, 0.0)))
        elif e.kind == "pulley":
            pts.append(Pulley(e.divisor))
        else:
            g = doc.geoms[e.name]
            if g.type not in ("sphere", "cylinder"):
                raise MJCFParseError(
                    f"tendon {tendon.name!r} wraps a {g.type} geom; MuJoCo wraps tendons "
                    "over spheres and cylinders only", file=doc.path,
                    element=f"tendon {tendon.name!r}", field="geom", value=e.name,
                    valid="a sphere or cylinder geom")
            pts.append(WrapSurface(f"{e.name}", g.type, g.size[0], side_frame=e.sidesite))
    return tuple(pts)


def mjcf_muscles(model) -> MuscleSet:
    """Every spatial tendon of an MJCF-loaded model as a muscle (see the module docstring)."""
    doc = model.mjcf
    if doc is None:
        raise MJCFParseError("the model was not loaded from MJCF", file=model.source,
                             valid="a model from load_model('model.xml')")
    acts = {a.tendon: a for a in doc.muscles}
    paths = {name: _path(doc, t) for name, t in doc.tendons.items()}
    if not paths:
        raise MJCFParseError("the MJCF model has no spatial tendons", file=doc.path,
                             field="<tendon><spatial>")
    # first pass with Table 1 parameters: the geometry, for acc0 and estimated ranges
    probe = MuscleSet(model, [Muscle(n, p, role="tendon") for n, p in paths.items()])
    ranges = None
    muscles = []
    for k, (name, pts) in enumerate(paths.items()):
        act = acts.get(name)
        if act is None:
            muscles.append(Muscle(name, pts, role="tendon",
                                  description=f"MJCF tendon {name!r} (no muscle actuator; "
                                  "Table 1 parameters)"))
            continue
        flags = ["fvmax and fpmax not mapped (Table 1 eccentric branch and PEC, scaled)",
                 "no PCSA in the MJCF: pcsa = F0 / 0.25 MPa",
                 f"activation time constants {act.timeconst_s} s not mapped"]
        lr = act.lengthrange_m
        if not lr[1] > lr[0]:
            if ranges is None:
                ranges = _length_ranges(probe)
            lr = tuple(ranges[k])
            flags.append("lengthrange not in the file: estimated over 400 seeded postures")
        if act.force_n > 0:
            f0 = act.force_n
        else:
            f0 = act.scale / _acc0(probe, k)
            flags.append(f"force not given: F0 = scale/acc0 = {f0:.4g} N (MuJoCo's "
                         "normalisation, not an anatomical force)")
        hill, lt, l0 = hill_from_mujoco(act, lr, f0)
        tendon = lt
        if lt < 0:  # MuJoCo allows it (an offset of the fibre length): fold it into l_m
            hill = hill.replace(l_m_m=l0 + lt, l_mslack_m=l0 + lt)
            tendon = 0.0
            flags.append(f"LT = {lt * 1e3:.4g} mm < 0 folded into l_m = L0 + LT")
        desc = (f"MJCF tendon {name!r}, muscle {act.name!r}: F0 = {f0:.4g} N, "
                f"L0 = {l0 * 1e3:.4g} mm, LT = {lt * 1e3:.4g} mm; flagged: "
                + "; ".join(flags))
        muscles.append(Muscle(act.name, pts, hill=hill, tendon_length_m=tendon, role="muscle",
                              description=desc))
    return MuscleSet(model, muscles)
