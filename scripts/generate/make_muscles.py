"""Generate the bundled muscle sets ``models/urdf/finger_muscles.toml`` and ``arm_muscles.toml``.

Finger (Maas et al. 2011, section 5): three muscles with Table 1 parameters and
F_im = 2.4 N, routed in the sagittal (x-z) plane over the bundled finger:

* MFDP, flexor digitorum profundus: palmar (-z), inserts on the distal phalanx, crosses
  MCP, PIP and DIP;
* MFDS, flexor digitorum superficialis: palmar, inserts on the medial phalanx, crosses
  MCP and PIP;
* MED, extensor digitorum: dorsal (+z), inserts on the distal phalanx, crosses all three.

At each joint a tendon crosses, it runs from a point on the proximal bone (``VIA_M``
before the joint centre) over a wrapping cylinder of radius ``d`` about the joint's flexion
axis, on the palmar or dorsal side, to a point on the distal bone (``VIA_M`` after it), both
points at the tendon's distance ``d`` from the axis. The cylinder holds the tendon like the
annular pulleys of the flexor sheath (and the extensor over the knuckle), so the moment arm
is exactly ``d`` at every flexion angle (palmar: flexion positive; dorsal: negative); two
bare via points instead would let the chord swing through the joint centre at about 34
degrees of flexion and reverse the moment arm. The distances are the calibration: the
flexors' are the
cadaver moment arms of Ketchum et al. (1978) as tabulated in finger-data.md (FDP: DIP 6.5,
PIP 9.8, MCP 10.1 mm; FDS: PIP 8.3, MCP 12.1 mm). No firm numbers were found for the
extensor; we assume its tendon runs on the dorsal bone surface with MCP 8.0, PIP 3.5 and
DIP 2.5 mm (smaller than the flexors', opposite in sign, as in the cadaver pattern).

Length consistency. The Table 1 muscle is short (l_m = 44.8 mm, with a stiff 0.74 mm
SEC) while a finger flexor's path from the hand to the distal phalanx is about 100 mm. As
in the anatomy, most of the path is external tendon: each muscle file entry carries an
inextensible ``tendon_length_m`` in series with the Hill unit, chosen here so that at the
straight posture, in isometric equilibrium at the pre-activation A0, the contractile
element sits at a stated operating point ``DL_CC0_M``: the flexors on the descending limb
(+6 mm, lengthened, as finger flexors are in extension, which leaves them about 13 mm of
shortening), the extensor at its optimal length (0 mm). So l_MTC = l_m + dl_SEC + dl_CC at
the start, within millimetres of l_m.

Arm (section 4): one Table 1 muscle (F_im = 11.2 N) from the wall, 31 mm above the
ball joint, to the top of the arm 34 mm from the joint, with no external tendon: its path
(46.0 mm) is the Hill unit itself, 1.2 mm longer than l_m.

Run ``python scripts/generate/make_muscles.py``; ``tests/muscles/test_muscles.py``
regenerates the files and requires them identical to the committed ones.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from scipy.optimize import brentq

REPO = Path(__file__).resolve().parents[2]
OUT_DIR = REPO / "models" / "urdf"

#: Distance of the two via points from the joint centre they span [m]. With the tendon held
#: on the joint's cylinder, the path through it shortens by R per radian of flexion; the
#: two tangent segments (about VIA_M each) must stay longer than that over the joint's
#: range: 2 x 10 mm > 9.8 mm x 1.9 rad at the PIP, the tightest case.
VIA_M = 10e-3
#: x of the muscle origins on the hand (behind the MCP) [m].
ORIGIN_X_M = -20e-3

#: Tendon distance from the flexion axis at each joint [m] (see the module docstring).
ARMS_M = {
    "MFDP": {"mcp": 10.1e-3, "pip": 9.8e-3, "dip": 6.5e-3},
    "MFDS": {"mcp": 12.1e-3, "pip": 8.3e-3},
    "MED": {"mcp": 8.0e-3, "pip": 3.5e-3, "dip": 2.5e-3},
}
#: Insertion: (body, x along it [m]).
INSERTION = {"MFDP": ("distal", 13e-3), "MFDS": ("middle", 13e-3), "MED": ("distal", 12e-3)}
SIDE = {"MFDP": -1.0, "MFDS": -1.0, "MED": +1.0}  # palmar -z, dorsal +z
#: CC operating point at the straight posture, isometric at A0 [m].
DL_CC0_M = {"MFDP": 6e-3, "MFDS": 6e-3, "MED": 0.0}
DESCRIPTION = {
    "MFDP": "flexor digitorum profundus: palmar, inserts on the distal phalanx",
    "MFDS": "flexor digitorum superficialis: palmar, inserts on the medial phalanx",
    "MED": "extensor digitorum: dorsal, inserts on the distal phalanx",
}

ARM_ORIGIN_M = (0.0, 0.0, 31e-3)  # on the wall, above the joint
ARM_INSERTION_M = (34e-3, 0.0, 0.0)  # on the arm's axis, 34 mm out


def finger_muscles():
    import musclefinger
    from musclefinger.muscles import (
        HillParameters,
        Muscle,
        PathPoint,
        WrapCylinder,
        force_length,
        pec_elongation,
        pec_force,
        sec_force,
    )

    model = musclefinger.load_model("finger")
    chain = [("hand", "mcp", "proximal"), ("proximal", "pip", "middle"),
             ("middle", "dip", "distal")]
    seg_len = {}
    for parent, joint, _ in chain[1:]:
        seg_len[parent] = float(model.pin.jointPlacements[model.joint_id(joint)].translation[0])
    hill = HillParameters.finger()
    muscles = []
    for name, arms in ARMS_M.items():
        side = SIDE[name]
        pts = [PathPoint("hand", (ORIGIN_X_M, 0.0, side * arms["mcp"]))]
        for parent, joint, child in chain:
            if joint not in arms:
                continue
            d = side * arms[joint]
            if parent != "hand":
                pts.append(PathPoint(parent, (round(seg_len[parent] - VIA_M, 12), 0.0, d)))
            # the tendon is held on a cylinder of radius |d| about the joint axis (y)
            pts.append(WrapCylinder(joint, arms[joint], (0.0, 1.0, 0.0), (0.0, 0.0, side)))
            pts.append(PathPoint(child, (VIA_M, 0.0, d)))
        body, x = INSERTION[name]
        last = [j for j in ("mcp", "pip", "dip") if j in arms][-1]
        pts.append(PathPoint(body, (x, 0.0, side * arms[last])))
        # tendon length: straight posture, isometric at A0, CC at DL_CC0_M
        dl_cc = DL_CC0_M[name]
        force = hill.a0 * hill.f_im_n * force_length(dl_cc, hill) + pec_force(
            pec_elongation(dl_cc, hill), hill)
        dl_sec = brentq(lambda x, f=force: sec_force(x, hill) - f, 0.0, 0.05, xtol=1e-16,
                        rtol=1e-15)
        l_mtc0 = hill.l_m_m + dl_sec + dl_cc
        m0 = Muscle(name, tuple(pts), hill, 0.0)
        path0 = float(musclefinger.muscles.MuscleSet(model, [m0]).path_lengths(model.neutral())[0])
        tendon = round(path0 - l_mtc0, 12)
        muscles.append(dataclasses.replace(
            m0, tendon_length_m=tendon,
            role="extensor" if side > 0 else "flexor", description=DESCRIPTION[name]))
    return muscles


# --------------------------------------------------------------------------------------
# the seven-muscle index finger (index7)
# --------------------------------------------------------------------------------------
#: Moment arms at the neutral posture [m] (+ flexion at MCP/PIP/DIP; abduction + radial,
#: i.e. towards +y), the set measured on MyoSuite's myoHand (myo-sim 0.2.3, MuJoCo 4.0.1;
#: attachments from the 2nd-Hand model of Lee et al. 2015, PLoS One 10:e0121712), see
#: models/README.md for each number beside the other published values.
INDEX7_ARMS_M = {
    "FDP": {"mcp": 9.58e-3, "abd": 0.70e-3, "pip": 6.86e-3, "dip": 4.33e-3},
    "FDS": {"mcp": 8.61e-3, "abd": 0.74e-3, "pip": 4.76e-3},
    "EDC": {"mcp": -8.73e-3, "abd": -0.42e-3, "pip": -5.21e-3, "dip": -3.57e-3},
    "EIP": {"mcp": -9.23e-3, "abd": 1.49e-3, "pip": -6.52e-3, "dip": -2.68e-3},
    "LU": {"mcp": 3.05e-3, "abd": 6.55e-3, "pip": -3.48e-3},
    "FDI": {"mcp": -4.23e-3, "abd": 5.91e-3},
    "FPI": {"mcp": 3.61e-3, "abd": -6.73e-3, "pip": -2.51e-3},
}
#: Insertion (body, x along it [m]) of each lumped path: the extensor mechanism is
#: modelled as one path per muscle, as in myoHand: EDC and EIP to the distal phalanx,
#: LU and FPI (through the lateral bands) to the medial phalanx, FDI to the proximal.
INDEX7_INSERTION = {"FDP": ("distal", 13e-3), "FDS": ("middle", 13e-3),
                    "EDC": ("distal", 12e-3), "EIP": ("distal", 12e-3),
                    "LU": ("middle", 13e-3), "FDI": ("proximal", 12e-3),
                    "FPI": ("middle", 13e-3)}
#: Muscles crossing the MCP without a pulley (two via points): FDI, whose MCP flexion arm
#: changes sign with MCP flexion (-4.23 mm at 0 deg, +6.38 mm at 45 deg in myoHand).
INDEX7_FREE_MCP = ("FDI",)
#: Architecture (Wu et al. 2008 index-finger model, as in the AnyBody Managed Model
#: Repository): PCSA [m^2] and optimal fibre length [m].
INDEX7_ARCH = {
    "FDP": (4.79e-4, 66e-3), "FDS": (4.79e-4, 70e-3), "EDC": (1.39e-4, 60e-3),
    "EIP": (1.12e-4, 60e-3), "LU": (0.28e-4, 66e-3), "FDI": (3.53e-4, 14e-3),
    "FPI": (2.80e-4, 15e-3),
}
#: Specific tension [Pa]: 30 N/cm^2, the value of the Wu et al. 2008 model (F0 = 30 N/cm^2 PCSA).
SPECIFIC_TENSION_PA = 0.30e6
#: CC operating point at the straight posture (isometric at A0), as a fraction of the
#: fibre length: the flexors on the descending limb (the finger's 6 mm / 44.8 mm), the
#: others at optimal length.
INDEX7_DL_CC0 = {"FDP": 6e-3 / 44.8e-3, "FDS": 6e-3 / 44.8e-3}
INDEX7_DESCRIPTION = {
    "FDP": "flexor digitorum profundus: palmar, inserts on the distal phalanx",
    "FDS": "flexor digitorum superficialis: palmar, inserts on the medial phalanx",
    "EDC": "extensor digitorum communis: dorsal, lumped path to the distal phalanx",
    "EIP": "extensor indicis proprius: dorsal, lumped path to the distal phalanx",
    "LU": "first lumbrical: palmar at the MCP, radial band dorsal at the PIP, medial phalanx",
    "FDI": "first dorsal interosseous: radial, via points at the MCP, proximal phalanx",
    "FPI": "first palmar interosseous: ulnar, palmar at the MCP, ulnar band, medial phalanx",
}
INDEX7_ROLE = {"FDP": "flexor", "FDS": "flexor", "EDC": "extensor", "EIP": "extensor",
               "LU": "intrinsic", "FDI": "intrinsic", "FPI": "intrinsic"}


def scaled_hill(pcsa_m2: float, fibre_m: float):
    """Table 1 scaled to a muscle's architecture (see models/README.md).

    Forces (F_im, F1, k1) scale with F0 = sigma PCSA over Table 1's 11.2 N; lengths (l1..l4,
    dl_SEC1, l_m, l_mslack) and v_max with the fibre length over Table 1's l_m = 44.8 mm
    (the Table 1 unit is taken as one fibre length), k2 inversely; the dimensionless
    shape parameters (fc, gamma, ksh, the eccentric branch), A0 and tau are Table 1's.
    """
    from musclefinger.muscles import HillParameters

    t1 = HillParameters()
    f0 = SPECIFIC_TENSION_PA * pcsa_m2
    sf, sl = f0 / t1.f_im_n, fibre_m / t1.l_m_m
    return t1.replace(
        l1_m=t1.l1_m * sl, l2_m=t1.l2_m * sl, l3_m=t1.l3_m * sl, l4_m=t1.l4_m * sl,
        v_max_m_s=t1.v_max_m_s * sl, k1_n=t1.k1_n * sf, k2_per_m=t1.k2_per_m / sl,
        f1_n=t1.f1_n * sf, dl_sec1_m=t1.dl_sec1_m * sl, l_m_m=fibre_m, f_im_n=f0,
        l_mslack_m=fibre_m, pcsa_m2=pcsa_m2)


def _tendon_length(model, muscle, dl_cc: float) -> float:
    """Inextensible tendon length putting the CC at ``dl_cc`` at the neutral posture."""
    import musclefinger
    from musclefinger.muscles import force_length, pec_elongation, pec_force, sec_force

    hill = muscle.hill
    force = hill.a0 * hill.f_im_n * force_length(dl_cc, hill) + pec_force(
        pec_elongation(dl_cc, hill), hill)
    dl_sec = brentq(lambda x, f=force: sec_force(x, hill) - f, 0.0, 0.05, xtol=1e-16,
                    rtol=1e-15)
    l_mtc0 = hill.l_m_m + dl_sec + dl_cc
    path0 = float(musclefinger.muscles.MuscleSet(model, [muscle]).path_lengths(
        model.neutral())[0])
    return round(path0 - l_mtc0, 12)


def index7_muscles():
    import musclefinger
    from musclefinger.muscles import Muscle, PathPoint, WrapCylinder

    model = musclefinger.load_model("index7")
    chain = [("hand", "mcp", "proximal"), ("proximal", "pip", "middle"),
             ("middle", "dip", "distal")]
    seg_len = {parent: float(model.pin.jointPlacements[model.joint_id(joint)].translation[0])
               for parent, joint, _ in chain[1:]}
    muscles = []
    for name, arms in INDEX7_ARMS_M.items():
        b = arms["abd"]  # lateral offset = abduction moment arm (module docstring)
        pts = [PathPoint("hand", (ORIGIN_X_M, b, -arms["mcp"]))]
        for parent, joint, child in chain:
            if joint not in arms:
                continue
            z = -arms[joint]  # flexion arm d > 0: palmar (-z)
            if parent != "hand":
                pts.append(PathPoint(parent, (round(seg_len[parent] - VIA_M, 12), b, z)))
            if not (joint == "mcp" and name in INDEX7_FREE_MCP):
                pts.append(WrapCylinder(joint, abs(z), (0.0, 1.0, 0.0),
                                        (0.0, 0.0, 1.0 if z > 0 else -1.0)))
            body, x = INDEX7_INSERTION[name]
            if child != body:
                pts.append(PathPoint(child, (VIA_M, b, z)))
        body, x = INDEX7_INSERTION[name]
        last = [j for j in ("mcp", "pip", "dip") if j in arms][-1]
        pts.append(PathPoint(body, (x, b, -arms[last])))
        pcsa, fibre = INDEX7_ARCH[name]
        hill = scaled_hill(pcsa, fibre)
        m0 = Muscle(name, tuple(pts), hill, 0.0)
        tendon = _tendon_length(model, m0, INDEX7_DL_CC0.get(name, 0.0) * fibre)
        muscles.append(dataclasses.replace(m0, tendon_length_m=tendon, role=INDEX7_ROLE[name],
                                           description=INDEX7_DESCRIPTION[name]))
    return muscles


# --------------------------------------------------------------------------------------
# passive joint properties
# --------------------------------------------------------------------------------------
# Published values (see models/README.md, "Passive joint properties", for the full table).
#
# Kamper DG, Hornby TG, Rymer WZ (2002). Extrinsic flexor muscles generate concurrent flexion
# of all three finger joints. J Biomech 35(12):1581-1589, doi:10.1016/S0021-9290(02)00229-4.
# Table 2, healthy subjects, index finger, wrist neutral and the finger's other joints held
# (system identification with angular perturbations about operating points from -10 to
# 60 deg of flexion): the static passive torque of each joint as a cubic of its flexion
# angle, tau_s = c3 th^3 + c2 th^2 + c1 th + c0 [N m, th in rad, positive flexing], and
# the joint damping B [N m s/rad]. The coefficients are as transcribed from the paper's
# Table 2 by the MyoSuite myo_sim project (myo_sim/build/data/passive_joint_moments.json,
# which states them checked against the PDF); the paper itself could not be read here.
#: Kamper et al. 2002 Table 2: (c3, c2, c1, c0) of tau_s [N m; rad].
KAMPER2002_STATIC = {
    "mcp": (-0.071, 0.145, -0.154, 0.029),  # Table 2, MCP
    "pip": (0.056, 0.016, -0.132, 0.015),  # Table 2, PIP
    "dip": (-0.103, 0.102, -0.052, -0.019),  # Table 2, DIP (zero at -14 deg, see README)
}
#: Kamper et al. 2002 Table 2: damping B [N m s/rad].
KAMPER2002_DAMPING = {"mcp": 0.0142, "pip": 0.0105, "dip": 0.0081}
#: Kamper et al. 2002: the operating points span -10..60 deg of flexion [rad].
KAMPER2002_RANGE_RAD = (-10.0 * 3.141592653589793 / 180.0, 60.0 * 3.141592653589793 / 180.0)
#: Fit grid spacing [rad] (0.5 deg) and the bounds of a fitted width [rad]. Wider than
#: 2 rad a term is linear over the whole range. The lower bound is the rule's width (0.1
#: rad): the published curves end short of the limits and do not resolve a narrower wall
#: (the DIP's least-squares optimum, 0.046 rad, fits 3 % better in rms than 0.1 rad), and
#: such a wall would need integrator steps below 0.2 ms.
PASSIVE_FIT_STEP_RAD = 0.5 * 3.141592653589793 / 180.0
PASSIVE_FIT_WIDTH_BOUNDS_RAD = (0.1, 2.0)
#: Significant digits of the fitted parameters in the files.
PASSIVE_DIGITS = 6

# Rules: every dof of the two models' default sets (finger_passive.toml, index7's
# [[passive]] tables), and the published set's MCP ab/adduction and axial rotation:
#: Width w of the elastic limit moment (it grows by e per w beyond a limit) [rad].
PASSIVE_WIDTH_RAD = 0.1
#: Elastic moment at a limit, as a fraction of the largest maximal isometric moment a
#: muscle of the set develops about that dof at the neutral posture (F_im |r|).
PASSIVE_LIMIT_FRACTION = 0.25
#: Damping time constant I_jj / c_j at the neutral posture [s].
PASSIVE_TAU_S = 0.025


def kamper2002_torque(joint: str, theta_rad):
    """Kamper et al. 2002 Table 2 static passive torque [N m] (positive flexing) at flexion
    angles ``theta_rad`` [rad]."""
    import numpy as np

    c3, c2, c1, c0 = KAMPER2002_STATIC[joint]
    t = np.asarray(theta_rad, dtype=float)
    return ((c3 * t + c2) * t + c1) * t + c0


def fit_double_exponential(theta_rad, moment_nm, lower_rad: float, upper_rad: float):
    """Least-squares fit of our limit moment to published moments at given angles.

    The moment ``A_lo exp((lower - th)/w_lo) - A_hi exp((th - upper)/w_hi)`` with the range
    fixed (the URDF's) has four free parameters; they are fitted by unweighted least
    squares of the moment [N m] over the angles (several starts, the best kept), the widths
    bounded by ``PASSIVE_FIT_WIDTH_BOUNDS_RAD``. Returns ``(A_lo, w_lo, A_hi, w_hi)`` rounded
    to ``PASSIVE_DIGITS`` significant digits and the fit's errors (of the rounded
    parameters): ``rms_nm``, ``max_nm`` and ``peak_nm`` (the largest published |moment|).
    """
    import numpy as np
    from scipy.optimize import least_squares

    th = np.asarray(theta_rad, dtype=float)
    y = np.asarray(moment_nm, dtype=float)

    def model(p):
        a, b, w, v = np.exp(p)
        return a * np.exp((lower_rad - th) / w) - b * np.exp((th - upper_rad) / v)

    lo_w, hi_w = np.log(PASSIVE_FIT_WIDTH_BOUNDS_RAD)
    best = None
    for w0 in (0.1, 0.3, 1.0):
        for a0 in (1e-3, 1e-2, 1e-1):
            p0 = np.log([a0, a0, w0, w0])
            r = least_squares(lambda p: model(p) - y, p0, method="trf",
                              bounds=([-40.0, -40.0, lo_w, lo_w], [5.0, 5.0, hi_w, hi_w]),
                              xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=20000)
            if best is None or r.cost < best.cost:
                best = r
    a, b, w, v = (float(f"{x:.{PASSIVE_DIGITS}g}") for x in np.exp(best.x))
    err = model(np.log([a, b, w, v])) - y
    return (a, w, b, v), {"rms_nm": float(np.sqrt(np.mean(err ** 2))),
                    "max_nm": float(np.abs(err).max()), "peak_nm": float(np.abs(y).max())}


def kamper2002_fit(joint: str, lower_rad: float, upper_rad: float):
    """Our parameters for ``joint`` fitted to Kamper et al. 2002 over the published
    operating points within the joint's range, up to the cubic's first stationary point
    (0.5 deg grid); see :func:`fit_double_exponential`. Returns ``(params, errors,
    (th0, th1))``."""
    import numpy as np

    th0 = max(KAMPER2002_RANGE_RAD[0], lower_rad)
    th1 = min(KAMPER2002_RANGE_RAD[1], upper_rad)
    # up to the cubic's first stationary point in the range: beyond it the published
    # polynomial turns back (the PIP's above 45.6 deg), which no restoring moment does
    c3, c2, c1, _ = KAMPER2002_STATIC[joint]
    stationary = [float(r.real) for r in np.roots([3 * c3, 2 * c2, c1])
                  if abs(r.imag) < 1e-12 and th0 < r.real < th1]
    th1 = min([th1] + stationary)
    n = int(round((th1 - th0) / PASSIVE_FIT_STEP_RAD)) + 1
    th = np.linspace(th0, th1, n)
    params, err = fit_double_exponential(th, kamper2002_torque(joint, th), lower_rad,
                                         upper_rad)
    return params, err, (th0, th1)


def passive_dofs(model, muscles):
    """Passive joint properties of a finger model (see models/README.md).

    Ranges: the URDF's (the fused MCP's from its three revolute joints); limit moment
    ``PASSIVE_LIMIT_FRACTION`` times the strongest muscle moment about the dof (at least
    the MCP flexion's for the MCP's other two dofs, unactuated on the paper's finger);
    damping from
    the time constant ``PASSIVE_TAU_S`` and the diagonal of the mass matrix at neutral.
    """
    import numpy as np
    import pinocchio as pin

    import musclefinger
    from musclefinger.passive import SPHERICAL_DOFS, PassiveDof

    mset = musclefinger.muscles.MuscleSet(model, muscles)
    q0 = model.neutral()
    arms = np.abs(mset.moment_arms(q0))  # (muscles, nv)
    fmax = np.array([m.hill.f_im_n for m in muscles])
    moment = (fmax[:, None] * arms).max(axis=0)  # [N m] per tangent component
    mass = pin.crba(model.pin, model.pin.createData(), q0)
    ball = model.fused[0]
    u = model.unfused
    dof_joint = {"axial": ball.revolute_joints[2], "flexion": ball.revolute_joints[1],
                 "abduction": ball.revolute_joints[0]}
    iv_mcp = model.pin.joints[model.joint_id(ball.name)].idx_v
    out = []
    flex_moment = moment[iv_mcp + SPHERICAL_DOFS["flexion"]]
    for dof in ("flexion", "abduction", "axial"):
        jid = u.getJointId(dof_joint[dof])
        iq = u.joints[jid].idx_q
        iv = iv_mcp + SPHERICAL_DOFS[dof]
        a = PASSIVE_LIMIT_FRACTION * max(moment[iv], flex_moment)
        out.append(PassiveDof(ball.name, dof, float(u.lowerPositionLimit[iq]),
                              float(u.upperPositionLimit[iq]), round(a, 9), PASSIVE_WIDTH_RAD,
                              round(float(mass[iv, iv]) / PASSIVE_TAU_S, 12)))
    for joint in ("pip", "dip"):
        j = model.pin.joints[model.joint_id(joint)]
        out.append(PassiveDof(joint, "flexion", float(model.pin.lowerPositionLimit[j.idx_q]),
                              float(model.pin.upperPositionLimit[j.idx_q]),
                              round(PASSIVE_LIMIT_FRACTION * float(moment[j.idx_v]), 9),
                              PASSIVE_WIDTH_RAD,
                              round(float(mass[j.idx_v, j.idx_v]) / PASSIVE_TAU_S, 12)))
    return out


def kamper2002_dofs(model, muscles, fits: list | None = None):
    """The published passive set ``kamper2002_passive.toml`` for the index finger's
    skeleton (shared by ``finger`` and ``index7``; see models/README.md).

    MCP flexion, PIP and DIP: the elastic moment fitted to Kamper et al. 2002 Table 2
    (their static passive torque of the healthy index finger, :func:`kamper2002_fit`) over
    the URDF's range, and their damping B. MCP ab/adduction and axial rotation (no
    published value found): :func:`passive_dofs`'s rules with ``muscles`` (index7's: the
    realistic muscle set). ``fits``, when given, receives one ``(joint, dof, errors, fit
    range)`` per fitted dof.
    """
    from musclefinger.passive import PassiveDof

    rules = {(d.joint, d.dof): d for d in passive_dofs(model, muscles)}
    out = []
    for (joint, dof), d in rules.items():
        if dof != "flexion":
            out.append(d)  # rule (no published value)
            continue
        (a, w, b, v), err, rng = kamper2002_fit(joint, d.lower_rad, d.upper_rad)
        if fits is not None:
            fits.append((joint, dof, err, rng))
        out.append(PassiveDof(joint, dof, d.lower_rad, d.upper_rad, a, w,
                              KAMPER2002_DAMPING[joint], upper_limit_moment_nm=b,
                              upper_width_rad=v))
    return out


def fit_report(fits) -> str:
    """Header lines stating each fit's quality (for the generated files)."""
    import math

    lines = ["Elastic moments of MCP flexion, PIP and DIP: least-squares fits of Kamper et al."
             " 2002 Table 2", "(static passive torque); damping: their Table 2 B. MCP "
             "ab/adduction and axial rotation:", "rules, with index7's muscles "
             "(models/README.md)."]
    for joint, dof, err, (th0, th1) in fits:
        lines.append(f"{joint}.{dof}: fit over {math.degrees(th0):.1f}..{math.degrees(th1):.1f}"
                     f" deg, rms {1e3 * err['rms_nm']:.2f} mN m, max {1e3 * err['max_nm']:.2f}"
                     f" mN m ({100 * err['max_nm'] / err['peak_nm']:.0f} % of the published "
                     f"peak {1e3 * err['peak_nm']:.1f} mN m)")
    return "\n".join(lines)


def arm_muscles():
    from musclefinger.muscles import HillParameters, Muscle, PathPoint

    return [Muscle(
        "M", (PathPoint("wall", ARM_ORIGIN_M), PathPoint("arm", ARM_INSERTION_M)),
        HillParameters(), 0.0, role="lifter",
        description="Table 1 muscle (rat m. gastrocnemius medialis), wall to arm")]


HEADER = (
    "Generated by scripts/generate/make_muscles.py from its documented parameters; "
    "edit that script\n"
    "(or write your own file in this format). SI units. See models/README.md."
)


def generate() -> dict[str, str]:
    """All generated muscle files: relative path -> text."""
    import tempfile

    import musclefinger
    from musclefinger.muscles import save_muscles, save_passive

    out = {}
    finger = finger_muscles()
    index7 = index7_muscles()
    index7_model = musclefinger.load_model("index7")
    index7_passive = passive_dofs(index7_model, index7)
    fits: list = []
    published = kamper2002_dofs(index7_model, index7, fits)
    # one published set for both skeletons: they must share the joints and their ranges
    finger_model = musclefinger.load_model("finger")
    finger_passive = passive_dofs(finger_model, finger)
    if [(d.joint, d.dof, d.lower_rad, d.upper_rad) for d in finger_passive] != \
            [(d.joint, d.dof, d.lower_rad, d.upper_rad) for d in published]:
        raise SystemExit("finger and index7 differ in their joints or ranges")
    with tempfile.TemporaryDirectory() as tmp:
        for fname, muscles, model, passive in (
                ("finger_muscles.toml", finger, "finger.urdf", None),
                ("arm_muscles.toml", arm_muscles(), "arm.urdf", None),
                ("index7_muscles.toml", index7, "index7.urdf", index7_passive)):
            path = save_muscles(muscles, Path(tmp) / fname, model_name=model, header=HEADER,
                                passive=passive)
            out[fname] = path.read_text()
        path = save_passive(finger_passive,
                            Path(tmp) / "finger_passive.toml", model_name="finger.urdf",
                            header=HEADER + "\nPassive joint properties of the paper's finger:"
                            " off by default;\nmuscles.with_passive(load_passive(model, "
                            "\"finger\")) turns them on.")
        out["finger_passive.toml"] = path.read_text()
        path = save_passive(published, Path(tmp) / "kamper2002_passive.toml",
                            model_name="finger.urdf, index7.urdf",
                            header=HEADER + "\nA published passive set for the index finger's "
                            "skeleton (finger.urdf and index7.urdf,\nwhich share joints and "
                            "ranges); not the default of either model: "
                            "load_passive(model,\n\"kamper2002\"), or [model] passive = "
                            "\"kamper2002\" in a problem file.\n" + fit_report(fits))
        out["kamper2002_passive.toml"] = path.read_text()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT_DIR)
    ap.add_argument("--check", action="store_true", help="compare only; exit 1 on a difference")
    args = ap.parse_args(argv)
    from musclefinger.fileio import sync_generated

    changed = sync_generated(generate(), args.out, check=args.check)
    if args.check and changed:
        print("differs from the generator: " + ", ".join(changed), file=sys.stderr)
        return 1
    for rel in [] if args.check else changed:
        print(f"wrote {args.out / rel}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
