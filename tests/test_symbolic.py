"""Tests of ``musclefinger.symbolic``: the CasADi mirror against numeric Pinocchio.

Every comparison uses 1e-12 relative (to the largest entry of the reference
quantity) or 1e-14 absolute tolerance. Randomness is seeded: Pinocchio's own
generator (``pin.seed``) for ``pin.randomConfiguration`` and
``numpy.random.default_rng`` for everything else. Run with ``-s`` to print the
worst error measured per quantity.

Where Pinocchio itself is less accurate than the mirror (SO(2)/SE(2) logarithms
for small angles and near ±π; the armature of ``JointModelRevoluteUnaligned``
missing from ``pin.computeKineticEnergy``) the test compares with the exact
answer instead and says so.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from musclefinger import lie, symbolic
from musclefinger.errors import ModelError, ParameterError, UnknownNameError, UnsupportedJointError
from musclefinger.joints import SUPPORTED_TYPES, JointKind, joint_axis, joint_kind, quaternion_slice
from musclefinger.symbolic import SymbolicModel

RTOL = 1e-12
ATOL = 1e-14
N_SAMPLES = 20
REFERENCES = {
    "local": pin.ReferenceFrame.LOCAL,
    "world": pin.ReferenceFrame.WORLD,
    "local_world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
}
REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
SO2 = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}
# Joints whose Pinocchio logarithm uses asin/acos of the rotation matrix and 1 - cos(θ): it can
# be exactly 0 for |θ| below ~1.5e-8, loses up to ~1e-12 absolute for small θ (SE(2)) and up to
# sqrt(eps) ~ 2e-8 near ±π (acos). The mirror uses atan2 and is exact to round-off there.
INEXACT_PIN_LOG = SO2 | {"JointModelPlanar"}

WORST: dict[str, float] = {}


# ------------------------------------------------------------------------------ helpers
def _np(x: object) -> np.ndarray:
    if isinstance(x, ca.DM):
        return x.full()
    return np.asarray(x, dtype=float)


def assert_close(quantity: str, got: object, want: object, what: str = "") -> None:
    """Assert ``max|got - want| <= max(ATOL, RTOL * max|want|)`` and record the error."""
    want = np.asarray(want, dtype=float)
    got = _np(got).reshape(want.shape)
    err = float(np.max(np.abs(got - want))) if want.size else 0.0
    scale = float(np.max(np.abs(want))) if want.size else 0.0
    if scale >= ATOL / RTOL:  # the relative tolerance applies
        WORST[quantity] = max(WORST.get(quantity, 0.0), err / scale)
    else:
        key = f"{quantity} (abs, |x| < {ATOL / RTOL:g})"
        WORST[key] = max(WORST.get(key, 0.0), err)
    assert err <= max(ATOL, RTOL * scale), (
        f"{quantity} {what}: max error {err:.3e} with scale {scale:.3e}\n got {got}\nwant {want}"
    )


@pytest.fixture(scope="session", autouse=True)
def _report_worst_errors():
    yield
    if WORST:
        print("\nworst error per quantity (relative; absolute where marked):")
        for name, value in sorted(WORST.items()):
            print(f"  {name:32s} {value:.2e}")


def example_robot_urdf(relpath: str) -> Path:
    """Locate a URDF of the example-robot-data wheel; skip the test if it is not installed."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    for f in dist.files or ():
        if f.as_posix().endswith("/" + relpath):
            return Path(str(dist.locate_file(f)))
    pytest.skip(f"example-robot-data does not ship {relpath}")


def finite_limits(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """Position limits with the infinite ones replaced: ±π for revolute, ±1 otherwise."""
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    for j in model.joints[1:]:
        sl = slice(j.idx_q, j.idx_q + j.nq)
        bound = math.pi if j.shortname() in REVOLUTE else 1.0
        lo[sl] = np.where(np.abs(lo[sl]) < 1e10, lo[sl], -bound)
        hi[sl] = np.where(np.abs(hi[sl]) < 1e10, hi[sl], bound)
    return lo, hi


def random_configurations(model: pin.Model, n: int, seed: int) -> list[np.ndarray]:
    lo, hi = finite_limits(model)
    pin.seed(seed)
    return [pin.normalize(model, pin.randomConfiguration(model, lo, hi)) for _ in range(n)]


def joint_types(model: pin.Model) -> Counter:
    return Counter(j.shortname() for j in model.joints[1:])


def is_branching(model: pin.Model) -> bool:
    return max(Counter(model.parents[1:]).values()) > 1


def rotation_slices(model: pin.Model) -> list[tuple[str, slice]]:
    """Tangent slices of the rotational part of every non-Euclidean joint."""
    out = []
    for j in model.joints[1:]:
        name = j.shortname()
        if name == "JointModelFreeFlyer":
            out.append((name, slice(j.idx_v + 3, j.idx_v + 6)))
        elif name == "JointModelSpherical":
            out.append((name, slice(j.idx_v, j.idx_v + 3)))
        elif name == "JointModelPlanar":
            out.append((name, slice(j.idx_v + 2, j.idx_v + 3)))
        elif name in SO2:
            out.append((name, slice(j.idx_v, j.idx_v + 1)))
    return out


# ------------------------------------------------------------------------ hand-built models
_CONTINUOUS_UNALIGNED_URDF = """<robot name="c"><link name="a"/><link name="b"/>
<joint name="j" type="continuous"><parent link="a"/><child link="b"/>
<axis xyz="0.3 -0.5 0.8"/></joint></robot>"""


def continuous_unaligned_joint() -> pin.JointModel:
    """A JointModelRevoluteUnboundedUnaligned with a generic axis.

    Pinocchio 4.1's Python binding of that joint has neither an axis constructor
    nor an ``axis`` attribute, so it is taken from a one-joint URDF.
    """
    return pin.buildModelFromXML(_CONTINUOUS_UNALIGNED_URDF).joints[1]


def _build_tree(name: str, spec: list[tuple[str | None, object, str]], seed: int) -> pin.Model:
    rng = np.random.default_rng(seed)

    def se3() -> pin.SE3:
        return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(scale=0.3, size=3))

    def inertia() -> pin.Inertia:
        rot = np.diag(rng.uniform(0.01, 0.1, 3)) + 0.005 * np.ones((3, 3))
        return pin.Inertia(float(rng.uniform(0.2, 2.0)), rng.normal(scale=0.1, size=3), rot)

    model = pin.Model()
    model.name = name
    for parent, joint, jname in spec:
        pid = 0 if parent is None else model.getJointId(parent)
        jid = model.addJoint(pid, joint, se3(), jname)
        model.appendBodyToJoint(jid, inertia(), pin.SE3.Identity())
        model.addJointFrame(jid)
        model.addBodyFrame(jname + "_body", jid, se3(), -1)
        model.addFrame(pin.Frame(jname + "_tip", jid, se3(), pin.FrameType.OP_FRAME))
    armature = rng.uniform(0.0, 0.1, model.nv)
    # pin.computeKineticEnergy (4.1) omits the armature of JointModelRevoluteUnaligned because
    # that joint's calc(q, v) never stores joint_v, while pin.crba includes it; keep those zero
    # here (test_armature_of_unaligned_revolute covers the mirror's consistent behaviour).
    for j in model.joints[1:]:
        if j.shortname() == "JointModelRevoluteUnaligned":
            armature[j.idx_v] = 0.0
    model.armature = armature
    model.gravity = pin.Motion(np.r_[rng.normal(size=3), 0.0, 0.0, 0.0])
    return model


def _unit(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


def all_joints_model() -> pin.Model:
    """Free-flyer root and every supported joint type, as a branching tree."""
    rng = np.random.default_rng(11)
    spec = [
        (None, pin.JointModelFreeFlyer(), "ff"),
        ("ff", pin.JointModelRX(), "rx"),
        ("rx", pin.JointModelRevoluteUnaligned(_unit(rng)), "rev_un"),
        ("rev_un", pin.JointModelRUBY(), "rub_y"),
        ("rub_y", pin.JointModelRY(), "ry"),
        ("ff", continuous_unaligned_joint(), "rub_un"),
        ("rub_un", pin.JointModelPZ(), "pz"),
        ("pz", pin.JointModelPrismaticUnaligned(_unit(rng)), "pr_un"),
        ("pr_un", pin.JointModelRUBX(), "rub_x"),
        ("ff", pin.JointModelSpherical(), "sph"),
        ("sph", pin.JointModelPlanar(), "planar"),
        ("planar", pin.JointModelTranslation(), "trans"),
        ("sph", pin.JointModelRZ(), "rz"),
        ("rz", pin.JointModelPX(), "px"),
        ("px", pin.JointModelPY(), "py"),
        ("py", pin.JointModelRUBZ(), "rub_z"),
    ]
    return _build_tree("all_joints", spec, seed=12)


def multi_root_model() -> pin.Model:
    """Every non-trivial joint type directly under the universe, each with a child."""
    rng = np.random.default_rng(21)
    spec = [
        (None, pin.JointModelSpherical(), "sph"),
        ("sph", pin.JointModelRevoluteUnaligned(_unit(rng)), "sph_child"),
        (None, pin.JointModelPlanar(), "planar"),
        ("planar", pin.JointModelSpherical(), "planar_child"),
        (None, pin.JointModelTranslation(), "trans"),
        ("trans", pin.JointModelRUBZ(), "trans_child"),
        (None, continuous_unaligned_joint(), "rub_un"),
        ("rub_un", pin.JointModelPrismaticUnaligned(_unit(rng)), "rub_un_child"),
        (None, pin.JointModelPrismaticUnaligned(_unit(rng)), "pr_un"),
        ("pr_un", pin.JointModelFreeFlyer(), "pr_un_child"),
    ]
    return _build_tree("multi_root", spec, seed=22)


# Which joint types each example-robot-data model must contain (guards the test's coverage).
ERD_MODELS: dict[str, tuple[str, bool, set[str], bool]] = {
    # name: (URDF path suffix, free-flyer root, joint types it must contain, branching)
    "erd_solo12_ff": ("solo_description/robots/solo12.urdf", True, {"JointModelFreeFlyer"}, True),
    "erd_talos_reduced_ff": (
        "talos_data/robots/talos_reduced.urdf",
        True,
        {"JointModelFreeFlyer", "JointModelRX", "JointModelRY", "JointModelRZ"},
        True,
    ),
    "erd_pr2": (
        "pr2_description/urdf/pr2.urdf",
        False,
        {"JointModelRUBX", "JointModelRevoluteUnaligned", "JointModelPZ"},
        True,
    ),
    "erd_panda": (
        "panda_description/urdf/panda.urdf",
        False,
        {"JointModelPrismaticUnaligned", "JointModelPY", "JointModelRZ"},
        True,
    ),
    "erd_double_pendulum_continuous": (
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
        False,
        {"JointModelRUBX"},
        False,
    ),
    "erd_kinova": ("kinova_description/robots/kinova.urdf", False, {"JointModelRUBZ"}, False),
    "erd_tiago_pro": (
        "tiago_pro_description/robots/tiago_pro.urdf",
        False,
        {"JointModelRUBZ", "JointModelRevoluteUnaligned", "JointModelPZ"},
        True,
    ),
    "erd_ur5": (
        "ur_description/urdf/ur5_robot.urdf",
        False,
        {"JointModelRY", "JointModelRZ"},
        False,
    ),
}

HAND_MODELS = {
    "sample_manipulator": pin.buildSampleModelManipulator,
    "all_joints": all_joints_model,
    "multi_root": multi_root_model,
}


def build_model(name: str) -> pin.Model:
    if name in HAND_MODELS:
        return HAND_MODELS[name]()
    path, free_flyer, _, _ = ERD_MODELS[name]
    urdf = str(example_robot_urdf(path))
    if free_flyer:
        return pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
    return pin.buildModelFromUrdf(urdf)


@dataclass
class Case:
    name: str
    model: pin.Model
    sym: SymbolicModel
    data: pin.Data
    qs: list[np.ndarray]
    vs: list[np.ndarray]
    q1s: list[np.ndarray]
    ts: list[float]


@pytest.fixture(scope="module", params=list(HAND_MODELS) + list(ERD_MODELS))
def case(request: pytest.FixtureRequest) -> Case:
    name = request.param
    model = build_model(name)
    seed = 1000 + sorted(list(HAND_MODELS) + list(ERD_MODELS)).index(name)
    rng = np.random.default_rng(seed)
    qs = random_configurations(model, N_SAMPLES, seed)
    q1s = random_configurations(model, N_SAMPLES, seed + 1)
    vs = [rng.normal(scale=1.5, size=model.nv) for _ in range(N_SAMPLES)]
    ts = [0.0, 1.0] + list(rng.uniform(0.0, 1.0, N_SAMPLES - 2))
    sym = SymbolicModel(model)
    core = ("integrate", "difference", "interpolate", "kinetic_energy", "potential_energy")
    for attr in (*core, "mass_matrix", "centre_of_mass"):
        getattr(sym, attr)
    for f in range(model.nframes):
        sym.frame_placement(f)
        for ref in REFERENCES:
            sym.frame_velocity(f, ref)
    return Case(name, model, sym, model.createData(), qs, vs, q1s, ts)


# ------------------------------------------------------------------- comparisons per model
def test_model_has_expected_joint_types(case: Case) -> None:
    types = joint_types(case.model)
    if case.name in ERD_MODELS:
        _, _, expected, branching = ERD_MODELS[case.name]
        assert expected <= set(types), types
        assert is_branching(case.model) == branching
    if case.name == "all_joints":
        assert set(types) == set(symbolic.SUPPORTED_JOINTS)
        assert is_branching(case.model)
    assert case.sym.joint_types == {
        case.model.names[i]: case.model.joints[i].shortname() for i in range(1, case.model.njoints)
    }
    assert (case.sym.nq, case.sym.nv) == (case.model.nq, case.model.nv)


def test_frame_placements(case: Case) -> None:
    m, d = case.model, case.data
    for q in case.qs:
        pin.framesForwardKinematics(m, d, q)
        for f in range(m.nframes):
            rot, pos = case.sym.frame_placement(f)(q)
            assert_close("frame rotation", rot, d.oMf[f].rotation, m.frames[f].name)
            assert_close("frame position [m]", pos, d.oMf[f].translation, m.frames[f].name)
            if f % 7 == 0:
                assert_close(
                    "frame position [m]", case.sym.frame_position(f)(q), d.oMf[f].translation
                )


def test_joint_placements(case: Case) -> None:
    m, d = case.model, case.data
    for q in case.qs[:5]:
        pin.forwardKinematics(m, d, q)
        for i in range(m.njoints):
            rot, pos = case.sym.joint_placement(i)(q)
            assert_close("joint rotation", rot, d.oMi[i].rotation, m.names[i])
            assert_close("joint position [m]", pos, d.oMi[i].translation, m.names[i])


def test_frame_velocities(case: Case) -> None:
    m, d = case.model, case.data
    for q, v in zip(case.qs, case.vs, strict=True):
        pin.forwardKinematics(m, d, q, v)
        for f in range(m.nframes):
            for ref, pref in REFERENCES.items():
                lin, ang = case.sym.frame_velocity(f, ref)(q, v)
                want = pin.getFrameVelocity(m, d, f, pref)
                got = np.r_[_np(lin).ravel(), _np(ang).ravel()]
                assert_close(f"frame velocity {ref}", got, want.vector, m.frames[f].name)


def test_joint_velocities(case: Case) -> None:
    m, d = case.model, case.data
    for q, v in zip(case.qs[:5], case.vs[:5], strict=True):
        pin.forwardKinematics(m, d, q, v)
        for i in range(m.njoints):
            for ref, pref in REFERENCES.items():
                lin, ang = case.sym.joint_velocity(i, ref)(q, v)
                got = np.r_[_np(lin).ravel(), _np(ang).ravel()]
                want = pin.getVelocity(m, d, i, pref).vector
                assert_close(f"joint velocity {ref}", got, want, m.names[i])
            assert case.sym.body_velocity(i) is case.sym.joint_velocity(i, "local")


def test_frame_jacobians(case: Case) -> None:
    m, d = case.model, case.data
    frames = range(0, m.nframes, max(1, m.nframes // 12))
    for q in case.qs[:4]:
        for f in frames:
            for ref, pref in REFERENCES.items():
                want = pin.computeFrameJacobian(m, d, q, f, pref)
                assert_close(f"frame Jacobian {ref}", case.sym.frame_jacobian(f, ref)(q), want)


def test_kinetic_energy(case: Case) -> None:
    m, d = case.model, case.data
    for q, v in zip(case.qs, case.vs, strict=True):
        want = pin.computeKineticEnergy(m, d, q, v)
        assert_close("kinetic energy [J]", case.sym.kinetic_energy(q, v), want)


def test_potential_energy(case: Case) -> None:
    m, d = case.model, case.data
    for q in case.qs:
        want = pin.computePotentialEnergy(m, d, q)
        assert_close("potential energy [J]", case.sym.potential_energy(q), want)


def test_mass_matrix(case: Case) -> None:
    m, d = case.model, case.data
    for q in case.qs:
        upper = np.triu(pin.crba(m, d, q))
        want = upper + np.triu(upper, 1).T
        got = _np(case.sym.mass_matrix(q))
        assert_close("mass matrix", got, want)
        assert np.array_equal(got, got.T)


def test_centre_of_mass(case: Case) -> None:
    m, d = case.model, case.data
    for q in case.qs:
        assert_close("centre of mass [m]", case.sym.centre_of_mass(q), pin.centerOfMass(m, d, q))


def _scaled_velocity(case: Case, k: int, scale: float) -> np.ndarray:
    v = case.vs[k]
    return v * (scale / max(np.max(np.abs(v)), 1e-300))


def test_integrate(case: Case) -> None:
    m = case.model
    for k, (q, v) in enumerate(zip(case.qs, case.vs, strict=True)):
        assert_close("integrate", case.sym.integrate(q, v), pin.integrate(m, q, v))
        # small, threshold-sized and large steps (free-flyer quaternion sign flip for |ω| > π)
        for scale in (0.0, 1e-9, 1e-4, 0.1, 0.2, 5.0):
            dv = _scaled_velocity(case, k, scale)
            assert_close("integrate", case.sym.integrate(q, dv), pin.integrate(m, q, dv))


def test_integrate_matches_pinocchio_normalisation(case: Case) -> None:
    """Pinocchio renormalises to first order; non-unit inputs give the same result."""
    m = case.model
    rng = np.random.default_rng(5)
    for q, v in zip(case.qs[:5], case.vs[:5], strict=True):
        for eps in (1e-8, 1e-4):
            qp = q * (1.0 + eps * rng.uniform(-1.0, 1.0, m.nq))
            assert_close(
                "integrate (non-unit q)", case.sym.integrate(qp, v), pin.integrate(m, qp, v)
            )


def test_difference(case: Case) -> None:
    m = case.model
    for q0, q1 in zip(case.qs, case.q1s, strict=True):
        assert_close("difference", case.sym.difference(q0, q1), pin.difference(m, q0, q1))
        assert_close("difference", case.sym.difference(q0, q0), np.zeros(m.nv))


def test_difference_inverts_integrate(case: Case) -> None:
    """``difference(q, integrate(q, dv)) == dv`` for small and moderate steps.

    ``q1`` comes from the mirror's own integrate: Pinocchio's SE(2) exponential
    divides by ω and loses ~eps |v| / ω for small ω, which would pollute the
    reference. The result is compared with Pinocchio too, except for SO(2)/SE(2)
    joints, whose Pinocchio logarithm is not accurate to 1e-12 for small angles
    (see INEXACT_PIN_LOG).
    """
    m = case.model
    inexact = np.zeros(m.nv, dtype=bool)
    for j in m.joints[1:]:
        if j.shortname() in INEXACT_PIN_LOG:
            inexact[j.idx_v : j.idx_v + j.nv] = True
    for k, q in enumerate(case.qs):
        for scale in (1e-9, 1e-5, 1e-3, 0.05, 0.1, 0.2, 1.0):
            dv = _scaled_velocity(case, k, scale)
            q1 = _np(case.sym.integrate(q, dv)).ravel()
            got = _np(case.sym.difference(q, q1)).ravel()
            assert_close("difference (round trip)", got, dv)
            assert_close("difference", got[~inexact], pin.difference(m, q, q1)[~inexact])


def test_interpolate(case: Case) -> None:
    m = case.model
    for q0, q1, t in zip(case.qs, case.q1s, case.ts, strict=True):
        assert_close("interpolate", case.sym.interpolate(q0, q1, t), pin.interpolate(m, q0, q1, t))


def test_interpolate_small_steps(case: Case) -> None:
    """``interpolate(q, q ⊕ dv, t) == q ⊕ t dv`` (exact answer; see INEXACT_PIN_LOG)."""
    m = case.model
    for k, (q, t) in enumerate(zip(case.qs, case.ts, strict=True)):
        for scale in (1e-9, 1e-3, 0.1):
            dv = _scaled_velocity(case, k, scale)
            q1 = pin.integrate(m, q, dv)
            want = pin.integrate(m, q, t * dv)
            assert_close("interpolate (small steps)", case.sym.interpolate(q, q1, t), want)


# ---------------------------------------------------------------- Lie-group special cases
@pytest.fixture(scope="module")
def all_joints() -> tuple[pin.Model, SymbolicModel]:
    model = all_joints_model()
    return model, SymbolicModel(model)


def test_difference_near_pi(all_joints: tuple[pin.Model, SymbolicModel]) -> None:
    """Rotations by π - δ: quaternion joints match Pinocchio, SO(2)/SE(2) match the exact angle.

    Pinocchio's SO(2) log is ``acos(trace / 2)`` there, whose error grows to
    ``sqrt(eps) ≈ 1.5e-8`` as δ -> 0; the mirror's ``atan2`` keeps round-off accuracy.
    """
    model, sym = all_joints
    rng = np.random.default_rng(3)
    rot = rotation_slices(model)
    for q in random_configurations(model, 12, seed=33):
        for delta in (1e-1, 1e-3, 1e-6, 1e-9):
            dv = rng.normal(scale=0.3, size=model.nv)
            for _, sl in rot:
                n = sl.stop - sl.start
                axis = _unit(rng) if n == 3 else rng.choice([-1.0, 1.0], size=1)
                dv[sl] = (math.pi - delta) * axis
            q1 = pin.integrate(model, q, dv)
            got = _np(sym.difference(q, q1)).ravel()
            want = pin.difference(model, q, q1)
            assert_close("difference near pi (round trip)", got, dv)
            for name, sl in rot:
                if name not in INEXACT_PIN_LOG:
                    assert_close("difference near pi", got[sl], want[sl], name)
            # interpolate (incl. Pinocchio's SO(2) "return q0 beyond π - 1e-6" branch); the
            # planar joint is left out because Pinocchio's SE(2) log is off by up to ~2e-8 here
            t = float(rng.uniform())
            got_q = _np(sym.interpolate(q, q1, t)).ravel()
            want_q = pin.interpolate(model, q, q1, t)
            for j in model.joints[1:]:
                if j.shortname() != "JointModelPlanar":
                    sl = slice(j.idx_q, j.idx_q + j.nq)
                    assert_close("interpolate near pi", got_q[sl], want_q[sl], j.shortname())


def test_so2_se2_logarithm_exact_where_pinocchio_rounds(
    all_joints: tuple[pin.Model, SymbolicModel],
) -> None:
    """Tiny planar/continuous rotations: the mirror returns the exact angle.

    (Pinocchio returns exactly 0 when rounding puts the trace above 2, i.e. for
    |θ| below about 1.5e-8, and loses accuracy through 1 - cos θ in SE(2).)
    """
    model, sym = all_joints
    q = random_configurations(model, 1, seed=44)[0]
    for angle in (1e-12, 3e-9, 1e-6, 1e-4):
        dv = np.zeros(model.nv)
        for _, sl in rotation_slices(model):
            dv[sl] = angle
        got = _np(sym.difference(q, pin.integrate(model, q, dv))).ravel()
        assert np.max(np.abs(got - dv)) <= 1e-15 + 1e-12 * angle


def _function_derivatives(sym: SymbolicModel, seed: int) -> ca.Function:
    """Jacobians and weighted Hessians of integrate, difference and interpolate."""
    rng = np.random.default_rng(seed)
    q, q1 = ca.SX.sym("q", sym.nq), ca.SX.sym("q1", sym.nq)
    v, t = ca.SX.sym("v", sym.nv), ca.SX.sym("t")
    wq, wv = rng.normal(size=sym.nq), rng.normal(size=sym.nv)
    qn = sym.integrate(q, v)
    dn = sym.difference(q, q1)
    it = sym.interpolate(q, q1, t)
    xi, xd, xt = ca.vertcat(q, v), ca.vertcat(q, q1), ca.vertcat(q, q1, t)
    outs = [
        qn,
        ca.jacobian(qn, xi),
        ca.hessian(ca.dot(wq, qn), xi)[0],
        dn,
        ca.jacobian(dn, xd),
        ca.hessian(ca.dot(wv, dn), xd)[0],
        it,
        ca.jacobian(it, xt),
        ca.hessian(ca.dot(wq, it), xt)[0],
        ca.jacobian(sym.difference(q, sym.integrate(q, v)), v),
    ]
    return ca.Function("derivatives", [q, v, q1, t], outs)


def test_derivatives_finite_at_zero_rotation(all_joints: tuple[pin.Model, SymbolicModel]) -> None:
    model, sym = all_joints
    fun = _function_derivatives(sym, seed=9)
    for q in random_configurations(model, 4, seed=55):
        for t in (0.0, 0.5, 1.0):
            outs = [_np(o) for o in fun(q, np.zeros(model.nv), q, t)]
            for o in outs:
                assert np.all(np.isfinite(o))
            # d/dv difference(q, integrate(q, v)) at v = 0 is the identity
            assert_close("d difference(q, q + v)/dv at 0", outs[-1], np.eye(model.nv))
            assert_close("integrate at v = 0", outs[0], q)
            assert_close("difference at q0 == q1", outs[3], np.zeros(model.nv))
            assert_close("interpolate at q0 == q1", outs[6], q)


def test_taylor_branches_are_continuous(all_joints: tuple[pin.Model, SymbolicModel]) -> None:
    """Values, Jacobians and Hessians do not jump where the Taylor branches switch.

    Steps of ±1e-9 (relative) on either side of the thresholds are compared with
    a step of the same size that stays on one side: a branch jump would show up
    as a difference between the two increments.
    """
    model, sym = all_joints
    fun = _function_derivatives(sym, seed=10)
    rng = np.random.default_rng(6)
    q = random_configurations(model, 1, seed=66)[0]
    direction = rng.normal(scale=0.2, size=model.nv)
    for _, sl in rotation_slices(model):
        direction[sl] = _unit(rng) if sl.stop - sl.start == 3 else 1.0
    exp_threshold = math.sqrt(lie.SMALL)  # |θ| where exp switches branch
    log_threshold = 2.0 * math.asin(math.sqrt(lie.SMALL))  # |vec(quat)| = sqrt(small)
    for radius in (exp_threshold, log_threshold):

        def evaluate(rel: float, radius: float = radius) -> list[np.ndarray]:
            dv = direction * radius * (1.0 + rel)
            q1 = pin.integrate(model, q, dv)
            return [_np(o) for o in fun(q, dv, q1, 0.3)]

        below2, below, above = evaluate(-3e-9), evaluate(-1e-9), evaluate(1e-9)
        for a, b, c in zip(below2, below, above, strict=True):
            jump = np.max(np.abs((c - b) - (b - a)))
            assert jump <= 1e-12 * (1.0 + np.max(np.abs(b))), jump


def test_armature_of_unaligned_revolute() -> None:
    """T includes every joint's armature, so that its Hessian is pin.crba.

    (pin.computeKineticEnergy 4.1 drops the armature of JointModelRevoluteUnaligned.)
    """
    model = all_joints_model()
    model.armature = np.linspace(0.05, 0.3, model.nv)
    sym = SymbolicModel(model)
    data = model.createData()
    rng = np.random.default_rng(8)
    for q in random_configurations(model, 5, seed=77):
        v = rng.normal(size=model.nv)
        upper = np.triu(pin.crba(model, data, q))
        mass = upper + np.triu(upper, 1).T
        assert_close(
            "kinetic energy with armature [J]", sym.kinetic_energy(q, v), 0.5 * v @ mass @ v
        )
        assert_close("mass matrix with armature", sym.mass_matrix(q), mass)


# ------------------------------------------------------------------------ API behaviour
def test_copies_and_does_not_mutate_the_input() -> None:
    model = pin.buildSampleModelManipulator()
    before = pin.Model(model)
    sym = SymbolicModel(model)
    sym.mass_matrix(pin.neutral(model))
    assert sym.model is not model
    assert model == before
    model.gravity = pin.Motion(np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert np.allclose(sym.model.gravity.linear, before.gravity.linear)


def test_accepts_object_holding_a_model_in_pin() -> None:
    class Holder:
        def __init__(self, model: pin.Model) -> None:
            self.pin = model

    model = pin.buildSampleModelManipulator()
    sym = SymbolicModel(Holder(model))
    q = pin.neutral(model)
    assert_close(
        "integrate", sym.integrate(q, np.ones(model.nv)), pin.integrate(model, q, np.ones(model.nv))
    )


@pytest.mark.parametrize("bad", [None, "model.urdf", 3, object()])
def test_rejects_non_models(bad: object) -> None:
    with pytest.raises(ModelError):
        SymbolicModel(bad)


def test_functions_are_built_once() -> None:
    sym = SymbolicModel(pin.buildSampleModelManipulator())
    assert sym.integrate is sym.integrate
    assert sym.mass_matrix is sym.mass_matrix
    name = sym.frame_names[5]
    assert sym.frame_placement(name) is sym.frame_placement(5)
    assert sym.frame_velocity(5, "world") is sym.frame_velocity(name, pin.ReferenceFrame.WORLD)
    assert sym.frame_velocity(5, "world") is not sym.frame_velocity(5, "local")
    assert sym.joint_placement("elbow_joint") is sym.joint_placement(sym.joint_id("elbow_joint"))
    assert sym.frame_jacobian(5) is sym.frame_jacobian(5, "LOCAL")


def test_unknown_names() -> None:
    sym = SymbolicModel(pin.buildSampleModelManipulator())
    with pytest.raises(UnknownNameError) as err:
        sym.frame_placement("elbow_jiont")
    assert err.value.suggestion == "elbow_joint"
    with pytest.raises(UnknownNameError):
        sym.frame_velocity(sym.nframes)
    with pytest.raises(UnknownNameError):
        sym.joint_velocity("nope")
    with pytest.raises(UnknownNameError):
        sym.joint_placement(-1)
    with pytest.raises(UnknownNameError) as err:
        sym.frame_velocity(1, "wrld")
    assert err.value.suggestion == "world"


def test_shape_errors() -> None:
    sym = SymbolicModel(pin.buildSampleModelManipulator())
    with pytest.raises(ParameterError):
        sym.integrate_sx(np.zeros(sym.nq + 1), np.zeros(sym.nv))
    with pytest.raises(ParameterError):
        sym.frame_position_sx(ca.SX.sym("q", 2), 1)
    with pytest.raises(ParameterError):
        sym.kinematics_sx(ca.SX.sym("q", sym.nq)).frame_velocity(3)


def _with_joint(joint: object, name: str = "bad_joint") -> pin.Model:
    model = pin.buildSampleModelManipulator()
    model.addJoint(model.getJointId("elbow_joint"), joint, pin.SE3.Identity(), name)
    return model


_MIMIC_URDF = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
<joint name="leader" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="bad_joint" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="leader" multiplier="2"/></joint>
</robot>"""


def _composite() -> pin.JointModelComposite:
    joint = pin.JointModelComposite()
    joint.addJoint(pin.JointModelRX())
    joint.addJoint(pin.JointModelRY())
    return joint


@pytest.mark.parametrize(
    ("make", "shortname"),
    [
        (
            lambda: _with_joint(pin.JointModelHelicalUnaligned(np.array([0.0, 0.6, 0.8]), 0.1)),
            "JointModelHelicalUnaligned",
        ),
        (lambda: _with_joint(pin.JointModelHX(0.1)), "JointModelHX"),
        (
            lambda: _with_joint(
                pin.JointModelUniversal(np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
            ),
            "JointModelUniversal",
        ),
        (lambda: _with_joint(pin.JointModelSphericalZYX()), "JointModelSphericalZYX"),
        (lambda: _with_joint(pin.JointModelEllipsoid(0.1, 0.2, 0.3)), "JointModelEllipsoid"),
        (lambda: _with_joint(_composite()), "JointModelComposite"),
        (lambda: pin.buildModelFromXML(_MIMIC_URDF, mimic=True), "JointModelMimic"),
    ],
    ids=["helical", "HX", "universal", "sphericalZYX", "ellipsoid", "composite", "mimic"],
)
def test_unsupported_joint_types_raise(make: object, shortname: str) -> None:
    model = make()
    with pytest.raises(UnsupportedJointError) as err:
        SymbolicModel(model)
    message = str(err.value)
    assert "bad_joint" in message
    assert shortname in message
    assert err.value.element == "bad_joint"
    assert err.value.value == shortname
    for supported in symbolic.SUPPORTED_JOINTS:
        assert supported in message
    assert joint_kind(model.joints[model.getJointId("bad_joint")]) is None


# ------------------------------------------------------------------- the joint taxonomy
EXPECTED_KINDS = {
    "rx": "revolute", "ry": "revolute", "rz": "revolute", "rev_un": "revolute",
    "rub_x": "revolute_unbounded", "rub_y": "revolute_unbounded",
    "rub_z": "revolute_unbounded", "rub_un": "revolute_unbounded",
    "px": "prismatic", "py": "prismatic", "pz": "prismatic", "pr_un": "prismatic",
    "sph": "spherical", "ff": "free_flyer", "planar": "planar", "trans": "translation",
}


def test_joint_kinds_axes_and_quaternions_of_every_supported_type() -> None:
    model = all_joints_model()
    data = model.createData()
    q = pin.neutral(model)
    seen = set()
    for i in range(1, model.njoints):
        j, name = model.joints[i], model.names[i]
        kind = joint_kind(j)
        assert kind == EXPECTED_KINDS[name] and isinstance(kind, JointKind), name
        assert joint_kind(j.shortname()) is kind
        seen.add(j.shortname())
        # the axis is the one Pinocchio's motion subspace carries (S = [linear; angular])
        j.calc(data.joints[i], q)
        S = np.asarray(data.joints[i].S, dtype=float).reshape(6, -1)
        axis = joint_axis(j)
        if kind in ("revolute", "revolute_unbounded"):
            np.testing.assert_allclose(axis, S[3:6, 0], rtol=0, atol=1e-15)
        elif kind == "prismatic":
            np.testing.assert_allclose(axis, S[0:3, 0], rtol=0, atol=1e-15)
        else:
            assert axis is None
        sl = quaternion_slice(j)
        if kind in ("spherical", "free_flyer"):
            assert sl.stop - sl.start == 4
            assert np.linalg.norm(q[sl]) == pytest.approx(1.0) and q[sl][3] == 1.0  # [x,y,z,w]
        else:
            assert sl is None
    assert seen == set(SUPPORTED_TYPES) == set(symbolic.SUPPORTED_JOINTS)


def test_zero_mass_model_has_no_centre_of_mass() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "j")
    sym = SymbolicModel(model)
    assert_close("potential energy [J]", sym.potential_energy(np.zeros(1)), 0.0)
    with pytest.raises(ModelError):
        sym.centre_of_mass  # noqa: B018


def test_model_without_joints() -> None:
    sym = SymbolicModel(pin.Model())
    assert (sym.nq, sym.nv) == (0, 0)
    assert sym.integrate(np.zeros(0), np.zeros(0)).shape == (0, 1)
    assert float(sym.kinetic_energy(np.zeros(0), np.zeros(0))) == 0.0


# ---------------------------------------------------------------- symbolic composition
def test_sx_building_blocks_compose(all_joints: tuple[pin.Model, SymbolicModel]) -> None:
    model, sym = all_joints
    data = model.createData()
    q = ca.SX.sym("q", sym.nq)
    v = ca.SX.sym("v", sym.nv)
    frames = ["rub_x_tip", "trans_body", "rub_z_tip", "ry"]
    kin = sym.kinematics_sx(q, v)
    placements = sym.placements_sx(q)
    velocities = sym.velocities_sx(q, v)
    assert len(placements) == len(velocities) == model.njoints
    big = ca.Function(
        "big",
        [q, v],
        [
            ca.vertcat(*[kin.frame_position(f) for f in frames]),
            ca.vertcat(*sym.frame_positions_sx(q, frames)),
            ca.vertcat(*[ca.vertcat(*kin.frame_velocity(f, "world")) for f in frames]),
            ca.vertcat(*[ca.reshape(r, 9, 1) for r, _ in placements]),
            ca.vertcat(*[ca.vertcat(*vel) for vel in velocities]),
            sym.kinetic_energy_sx(q, v) + sym.potential_energy_sx(q),
            sym.centre_of_mass_sx(q),
            sym.mass_matrix_sx(q),
            sym.integrate_sx(q, v),
            sym.difference_sx(q, sym.integrate_sx(q, v)),
            sym.interpolate_sx(q, sym.integrate_sx(q, v), 0.25),
            sym.frame_placement_sx(q, frames[0])[1],
            sym.frame_position_sx(q, frames[1]),
            ca.vertcat(*sym.frame_velocity_sx(q, v, frames[2], "local_world_aligned")),
        ],
    )
    rng = np.random.default_rng(4)
    for q0 in random_configurations(model, 3, seed=88):
        v0 = rng.normal(size=model.nv)
        out = big(q0, v0)
        pin.forwardKinematics(model, data, q0, v0)
        pin.updateFramePlacements(model, data)
        ids = [model.getFrameId(f) for f in frames]
        want_pos = np.concatenate([data.oMf[i].translation for i in ids])
        assert_close("frame position [m]", out[0], want_pos)
        assert_close("frame position [m]", out[1], want_pos)
        want_vel = np.concatenate(
            [pin.getFrameVelocity(model, data, i, pin.ReferenceFrame.WORLD).vector for i in ids]
        )
        assert_close("frame velocity world", out[2], want_vel)
        want_rot = np.concatenate(
            [data.oMi[i].rotation.reshape(-1, order="F") for i in range(model.njoints)]
        )
        assert_close("joint rotation", out[3], want_rot)
        assert_close("joint velocity local", out[4], np.concatenate([x.vector for x in data.v]))
        energy = pin.computeKineticEnergy(model, data, q0, v0)
        energy += pin.computePotentialEnergy(model, data, q0)
        assert_close("kinetic energy [J]", out[5], energy)
        assert_close("centre of mass [m]", out[6], pin.centerOfMass(model, data, q0))
        assert_close("mass matrix", out[7], _np(sym.mass_matrix(q0)))
        qn = pin.integrate(model, q0, v0)
        assert_close("integrate", out[8], qn)
        assert_close("difference", out[9], pin.difference(model, q0, qn))
        assert_close("interpolate", out[10], pin.interpolate(model, q0, qn, 0.25))
        assert_close("frame position [m]", out[11], want_pos[:3])
        assert_close("frame position [m]", out[12], want_pos[3:6])
        lin, ang = sym.frame_velocity(frames[2], "local_world_aligned")(q0, v0)
        assert_close(
            "frame velocity local_world_aligned", out[13], np.r_[_np(lin).ravel(), _np(ang).ravel()]
        )


def test_functions_accept_sx_and_mx_symbols(all_joints: tuple[pin.Model, SymbolicModel]) -> None:
    model, sym = all_joints
    q0 = random_configurations(model, 1, seed=99)[0]
    v0 = np.linspace(-1.0, 1.0, model.nv)
    for kind in (ca.SX, ca.MX):
        q, v = kind.sym("q", sym.nq), kind.sym("v", sym.nv)
        fun = ca.Function(
            "f",
            [q, v],
            [
                sym.integrate(q, v),
                sym.kinetic_energy(q, v),
                sym.frame_placement("sph_tip")(q)[1],
                ca.jacobian(sym.kinetic_energy(q, v), v),
            ],
        )
        out = fun(q0, v0)
        assert_close("integrate", out[0], pin.integrate(model, q0, v0))
        assert_close("kinetic energy [J]", out[1], sym.kinetic_energy(q0, v0))
        assert_close("frame position [m]", out[2], sym.frame_placement("sph_tip")(q0)[1])
        assert_close("momentum", out[3], _np(sym.mass_matrix(q0)) @ v0)
    # The SX building blocks also accept MX expressions.
    q = ca.MX.sym("q", sym.nq)
    fun = ca.Function("g", [q], [sym.frame_position_sx(q, "sph_tip")])
    assert_close("frame position [m]", fun(q0), sym.frame_position("sph_tip")(q0))


@pytest.mark.skipif(
    importlib.util.find_spec("pinocchio.casadi") is None, reason="pinocchio.casadi not available"
)
def test_cross_check_with_pinocchio_casadi(all_joints: tuple[pin.Model, SymbolicModel]) -> None:
    import pinocchio.casadi as cpin

    model, sym = all_joints
    cmodel = cpin.Model(model)
    cdata = cmodel.createData()
    q, v = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv)
    cpin.forwardKinematics(cmodel, cdata, q, v)
    cpin.updateFramePlacements(cmodel, cdata)
    frame = model.getFrameId("rub_z_tip")
    ref = ca.Function(
        "ref",
        [q, v],
        [
            cpin.integrate(cmodel, q, v),
            cdata.oMf[frame].translation,
            cpin.getFrameVelocity(cmodel, cdata, frame, pin.ReferenceFrame.WORLD).vector,
            cpin.computeKineticEnergy(cmodel, cdata, q, v),
        ],
    )
    rng = np.random.default_rng(12)
    for q0 in random_configurations(model, 5, seed=111):
        v0 = rng.normal(size=model.nv)
        want = [_np(o) for o in ref(q0, v0)]
        lin, ang = sym.frame_velocity(frame, "world")(q0, v0)
        assert_close("integrate (pinocchio.casadi)", sym.integrate(q0, v0), want[0])
        assert_close("frame position (pinocchio.casadi)", sym.frame_position(frame)(q0), want[1])
        got = np.r_[_np(lin).ravel(), _np(ang).ravel()]
        assert_close("frame velocity (pinocchio.casadi)", got, want[2])
        assert_close("kinetic energy (pinocchio.casadi)", sym.kinetic_energy(q0, v0), want[3])

