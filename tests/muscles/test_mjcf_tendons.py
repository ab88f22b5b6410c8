"""MJCF spatial tendons as muscle paths, checked against MuJoCo's own tendon lengths and
Jacobians (and finite differences of its lengths), in numeric and CasADi form."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import musclefinger as mf
from musclefinger.errors import MJCFParseError
from musclefinger.model.myo import myo_available
from musclefinger.muscles import wrap_state_changes

mujoco = pytest.importorskip("mujoco")
DATA = Path(__file__).resolve().parents[1] / "data" / "mjcf"
needs_myo = pytest.mark.skipif(not myo_available(), reason="needs the myo extra (myo-sim)")


class MuJoCoTwin:
    """The same MJCF file in MuJoCo, with the maps between the two."""

    def __init__(self, model, muscles, mj=None):
        self.model, self.muscles = model, muscles
        self.mj = mujoco.MjModel.from_xml_path(str(model.source)) if mj is None else mj
        self.data = mujoco.MjData(self.mj)
        tendon_of = {a.name: a.tendon for a in model.mjcf.muscles}
        self.tids = [mujoco.mj_name2id(self.mj, mujoco.mjtObj.mjOBJ_TENDON,
                                       tendon_of.get(n, n)) for n in muscles.names]
        assert min(self.tids) >= 0 and len(set(self.tids)) == self.mj.ntendon
        self.joints = []  # (qposadr, dofadr, pinocchio idx_q, idx_v)
        for j in range(self.mj.njnt):
            jm = model.pin.joints[model.joint_id(
                mujoco.mj_id2name(self.mj, mujoco.mjtObj.mjOBJ_JOINT, j))]
            self.joints.append((self.mj.jnt_qposadr[j], self.mj.jnt_dofadr[j], jm.idx_q,
                                jm.idx_v, self.mj.jnt_range[j]))

    def postures(self, seed, n):
        rng = np.random.default_rng(seed)
        for _ in range(n):
            qpos = self.mj.qpos0.copy()
            q = self.model.neutral()
            for qa, _, iq, _, (lo, hi) in self.joints:
                qpos[qa] = q[iq] = rng.uniform(lo, hi)
            yield q, qpos

    def lengths(self, qpos):
        self.data.qpos[:] = qpos
        mujoco.mj_fwdPosition(self.mj, self.data)
        return self.data.ten_length[self.tids].copy()

    def jacobian(self, qpos):
        """MuJoCo's dL/dq (ten_J) in Pinocchio's tangent order."""
        self.lengths(qpos)
        dense = np.zeros((self.mj.ntendon, self.mj.nv))
        mujoco.mju_sparse2dense(dense, self.data.ten_J, self.mj.ten_J_rownnz,
                                self.mj.ten_J_rowadr, self.mj.ten_J_colind)
        out = np.zeros((len(self.tids), self.model.nv))
        for _, da, _, iv, _ in self.joints:
            out[:, iv] = dense[self.tids, da]
        return out

    def fd_jacobian(self, qpos, h=1e-6):
        """Central differences of MuJoCo's lengths, in Pinocchio's tangent order."""
        out = np.zeros((len(self.tids), self.model.nv))
        for qa, _, _, iv, _ in self.joints:
            up, dn = qpos.copy(), qpos.copy()
            up[qa] += h
            dn[qa] -= h
            out[:, iv] = (self.lengths(up) - self.lengths(dn)) / (2 * h)
        return out


def compare(model, muscles, seed, n=200, fd_every=0, with_states=False, mj=None):
    twin = MuJoCoTwin(model, muscles, mj)
    worst = {"length_m": 0.0, "arm_vs_ten_J_m": 0.0, "arm_vs_fd_m": 0.0}
    states = []
    for i, (q, qpos) in enumerate(twin.postures(seed, n)):
        worst["length_m"] = max(worst["length_m"], float(np.abs(
            muscles.path_lengths(q) - twin.lengths(qpos)).max()))
        jac = muscles.length_jacobian(q)
        worst["arm_vs_ten_J_m"] = max(worst["arm_vs_ten_J_m"],
                                      float(np.abs(jac - twin.jacobian(qpos)).max()))
        if fd_every and i % fd_every == 0:
            worst["arm_vs_fd_m"] = max(worst["arm_vs_fd_m"],
                                       float(np.abs(jac - twin.fd_jacobian(qpos)).max()))
        if with_states:
            states.append(muscles.wrap_states(q))
    return worst, states


def test_wrap_cases_match_mujoco():
    """Each MuJoCo wrap case in a small file: sphere and cylinder without and with a side
    site, side sites inside a sphere and a cylinder, pulley branches with divisors 2 and 3;
    200 seeded postures within the joint ranges."""
    model = mf.load_model(DATA / "wraps.xml")
    muscles = mf.load_muscles(model, DATA / "wraps.xml")
    worst, states = compare(model, muscles, seed=11, n=200, fd_every=10, with_states=True)
    assert worst["length_m"] < 1e-12
    # the inside wrap's touching point: MuJoCo stops Newton at its tolerance, we polish
    assert worst["arm_vs_ten_J_m"] < 1e-8
    assert worst["arm_vs_fd_m"] < 1e-8
    # every conditional wrap is seen both engaged and straight, and the inside wraps inside
    for k, name in enumerate(muscles.names):
        seen = np.array([s[k] for s in states])
        for w in range(seen.shape[1]):
            assert len(set(seen[:, w])) >= 2, (name, w)
    inside = np.array([s[muscles.names.index("inside")] for s in states])
    assert (inside == 2).any(axis=0).all()


def test_symbolic_wraps_agree_with_numeric_and_stay_finite():
    model = mf.load_model(DATA / "wraps.xml")
    muscles = mf.load_muscles(model, DATA / "wraps.xml")
    sym = muscles.symbolic
    qs = ca.SX.sym("q", model.nq)
    f = ca.SX.sym("f", len(muscles))
    hess = ca.Function("h", [qs, f], [ca.hessian(ca.dot(f, sym.lengths(qs)), qs)[0]])
    rng = np.random.default_rng(5)
    lo, hi = model.pin.lowerPositionLimit, model.pin.upperPositionLimit
    for _ in range(100):
        q = rng.uniform(lo, hi)
        force = rng.uniform(0.0, 10.0, len(muscles))
        assert np.allclose(np.array(sym.lengths(q)).ravel(), muscles.lengths(q),
                           rtol=0, atol=1e-14)
        assert np.allclose(np.array(sym.length_jacobian(q)), muscles.length_jacobian(q),
                           rtol=0, atol=1e-13)
        # Q by reverse differentiation through the wraps (the Newton iteration too)
        q_sym = np.array(sym.generalized_force(q, force)).ravel()
        assert np.all(np.isfinite(q_sym))
        assert np.allclose(q_sym, muscles.generalized_force(q, force), rtol=0, atol=1e-12)
        assert np.all(np.isfinite(np.array(hess(q, force))))


def test_wrap_state_changes_along_a_sweep():
    model = mf.load_model(DATA / "wraps.xml")
    muscles = mf.load_muscles(model, DATA / "wraps.xml")
    qs = np.zeros((81, model.nq))
    qs[:, model.pin.joints[model.joint_id("j1")].idx_q] = np.linspace(-1.5, 1.5, 81)
    changes = wrap_state_changes(muscles, qs)
    assert changes
    for c in changes:  # each reported change is a real change of state between nodes
        k = muscles.names.index(c["muscle"])
        assert muscles.wrap_states(qs[c["node"] - 1])[k][c["wrap"]] == c["from"]
        assert muscles.wrap_states(qs[c["node"]])[k][c["wrap"]] == c["to"]
    assert wrap_state_changes(muscles, qs[:1]) == []


@needs_myo
def test_myofinger_tendons_match_mujoco():
    """myoFinger: five tendons, two pulley branches, side sites; 200 postures."""
    model = mf.load_model("myofinger")
    muscles = mf.load_muscles(model, "myofinger")
    assert muscles.names == ("extn", "mflx", "dflx", "adabR", "adabL")  # file order
    worst, _ = compare(model, muscles, seed=3, n=200)
    assert worst["length_m"] < 1e-12 and worst["arm_vs_ten_J_m"] < 1e-12


def _myohand_spec_model():
    """myoHand compiled by MuJoCo from myo-sim's own spec (not from the flat file)."""
    import warnings

    import myo_sim

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # myo-sim's empty attach prefix
        return myo_sim.load_spec("myohand").compile()


@needs_myo
def test_myohand_flat_file_keeps_the_specs_numbers():
    """The cached flat file compiles to the spec's own model: every geometric, inertial,
    joint and tendon array equal to round-off (MuJoCo's writer alone rounds to six
    significant digits: up to 5e-7 m on sites and geoms)."""
    from_spec = _myohand_spec_model()
    from_file = mujoco.MjModel.from_xml_path(str(mf.load_model("myohand").source))
    for name in ("site_pos", "site_quat", "site_size", "body_pos", "body_quat", "body_ipos",
                 "body_iquat", "body_mass", "body_inertia", "geom_pos", "geom_quat",
                 "geom_size", "jnt_pos", "jnt_axis", "jnt_range", "dof_armature",
                 "dof_damping", "tendon_lengthspring", "wrap_prm", "actuator_gainprm",
                 "actuator_biasprm", "actuator_lengthrange"):
        a, b = getattr(from_spec, name), getattr(from_file, name)
        assert a.shape == b.shape, name
        assert np.max(np.abs(a - b), initial=0.0) <= 1e-15 * max(1.0, np.max(np.abs(a))), name


@needs_myo
@pytest.mark.slow
def test_myohand_tendons_match_mujoco():
    """myoHand: 39 tendons over 63 wraps (11 inside side sites); 200 postures, against
    MuJoCo's model compiled from myo-sim's spec."""
    model = mf.load_model("myohand")
    muscles = mf.load_muscles(model, "myohand")
    assert len(muscles) == 39
    worst, _ = compare(model, muscles, seed=4, n=200, fd_every=25, mj=_myohand_spec_model())
    assert worst["length_m"] < 1e-12
    assert worst["arm_vs_ten_J_m"] < 1e-8 and worst["arm_vs_fd_m"] < 1e-8


@needs_myo
def test_hill_mapping_against_mujoco_compiler():
    """myoFinger gives neither force nor lengthrange: F0 = scale/acc0 as MuJoCo's
    compiler computes it, the length range estimated (and flagged)."""
    model = mf.load_model("myofinger")
    muscles = mf.load_muscles(model, "myofinger")
    mj = mujoco.MjModel.from_xml_path(str(model.source))
    data = mujoco.MjData(mj)
    mujoco.mj_setConst(mj, data)
    for i in range(mj.nu):
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, i)
        m = muscles[name]
        assert "scale/acc0" in m.description and "lengthrange" in m.description
        # MuJoCo's own F0 = scale / acc0 (acc0 = |M^-1 J^T| at qpos0)
        assert mj.actuator_gainprm[i, 2] < 0
        assert m.hill.f_im_n == pytest.approx(mj.actuator_gainprm[i, 3] / mj.actuator_acc0[i],
                                              rel=1e-9)
        # L0 from the estimated range against MuJoCo's compiled one
        lr_mj = mj.actuator_lengthrange[i]
        l0_mj = (lr_mj[1] - lr_mj[0]) / (mj.actuator_gainprm[i, 1] - mj.actuator_gainprm[i, 0])
        l0 = -m.hill.v_max_m_s / 1.5  # v_max = -vmax L0 (vmax = 1.5 L0/s)
        assert l0 == pytest.approx(l0_mj, rel=0.2)
        assert m.hill.l1_m == pytest.approx(-0.5 * l0)  # (lmin - 1) L0


def test_hill_mapping_given_values():
    model = mf.load_model(DATA / "wraps.xml")
    m = mf.load_muscles(model, DATA / "wraps.xml")["m_pulley"]
    l0 = (0.13 - 0.10) / (1.05 - 0.75)
    assert m.hill.f_im_n == 20.0 and m.hill.l_m_m == pytest.approx(l0)
    assert m.tendon_length_m > 0
    assert m.tendon_length_m == pytest.approx(0.10 - 0.75 * l0)
    assert m.hill.l4_m == pytest.approx(0.6 * l0)
    assert "scale/acc0" not in m.description and "PCSA" in m.description


def test_tendon_over_a_box_is_refused(tmp_path):
    bad = tmp_path / "box.xml"
    bad.write_text("""<mujoco><worldbody><site name="o"/><body name="b" pos="0.1 0 0">
      <joint name="j"/><geom name="g" type="box" size="0.01 0.01 0.01"/>
      <site name="i" pos="0.05 0 0"/></body></worldbody>
      <tendon><spatial name="t"><site site="o"/><geom geom="g"/><site site="i"/></spatial>
      </tendon></mujoco>""")
    model = mf.load_model(bad)
    with pytest.raises(MJCFParseError, match="spheres and cylinders"):
        mf.load_muscles(model, bad)
    with pytest.raises(mf.errors.MuscleFileError, match="loaded from"):
        mf.load_muscles(model, DATA / "wraps.xml")
    # a lengthrange that leaves no room for the tendon
    text = (DATA / "wraps.xml").read_text().replace('lengthrange="0.10 0.13"',
                                                    'lengthrange="0.05 0.09"')
    short = tmp_path / "short.xml"
    short.write_text(text)
    m = mf.load_muscles(mf.load_model(short), short)["m_pulley"]
    l0 = (0.09 - 0.05) / 0.3
    assert m.tendon_length_m == 0.0 and "folded into l_m" in m.description
    # the same CC elongation as MuJoCo's fibre: l_MTC - l_m = path - LT - L0
    assert m.hill.l_m_m == pytest.approx(l0 + (0.05 - 0.75 * l0))


def test_default_muscles_pulley_checks_and_file_writer(tmp_path):
    model = mf.load_model(DATA / "wraps.xml")
    muscles = mf.load_muscles(model)  # an MJCF model's default muscle set: its tendons
    assert "m_pulley" in muscles.names  # the muscle actuator on the tendon "pulley"
    pulley = muscles["m_pulley"].points
    assert [type(p).__name__ for p in pulley].count("Pulley") == 2
    with pytest.raises(mf.errors.MusclePathError, match="divisor"):
        mf.Muscle("bad", (pulley[0], mf.Pulley(0.0), pulley[0], pulley[2]))
    with pytest.raises(mf.errors.MusclePathError, match="pulley must stand"):
        mf.Muscle("bad", (pulley[0], pulley[2], mf.Pulley(2.0)))
    with pytest.raises(mf.errors.MuscleFileError, match="does not hold"):
        mf.muscles.save_muscles(muscles, tmp_path / "m.toml")
    # a pulley branch counts 1/divisor: the tendon's length is the branches' weighted sum
    q = model.neutral()
    parts = [mf.Muscle("a", pulley[:3]), mf.Muscle("b", pulley[4:7]),
             mf.Muscle("c", pulley[8:])]
    branches = mf.MuscleSet(model, parts).path_lengths(q)
    assert muscles.path_lengths(q)[muscles.names.index("m_pulley")] == pytest.approx(
        branches[0] + branches[1] / 2 + branches[2] / 3, abs=1e-15)
