"""Discrete mechanics on the configuration Lie group (eq. 5-12), shared by simulation and DMOCC.

Everything here is a CasADi function built once from the CasADi mirror of the
``pinocchio.Model`` (:class:`musclefinger.SymbolicModel`) and the muscle set:

* the midpoint discrete Lagrangian (eq. 5)
  ``L_d(q0, q1) = h L(interpolate(q0, q1, 1/2), difference(q0, q1)/h)``
  with ``L = T - V``;
* its slot derivatives in the tangent space, obtained by perturbing a node with
  ``integrate``: ``D1 L_d(q0, q1) = d/de L_d(integrate(q0, e), q1)`` and
  ``D2 L_d(q0, q1) = d/de L_d(q0, integrate(q1, e))`` at ``e = 0`` (the tangent-space form
  of the nodal reparametrisation, eq. 11-12: the unknown of a step is the increment u with
  ``q1 = integrate(q0, u)``, and the constraints of the chain hold by construction);
* the muscle forces: tensions ``F = F_SEC(l_MTC(q) - dl_CC - l_m)`` (eq. 15-16, 20) and
  their generalised force ``Q(q, dl_CC) = -(dl_MTC/du)^T F``; the left and right discrete
  forces of eq. (6) by the trapezoidal rule, ``f-_n = f+_n = h/2 Q_n``;
* passive joint properties (:mod:`musclefinger.passive`, given or the muscle set's):
  the elastic limit potential ``V_p(q)`` is part of ``V`` in ``L = T - V`` (midpoint rule,
  like gravity), so the scheme stays symplectic; joint damping enters as the discrete
  forces of a step ``f-_n = f+_n = -C u_n / 2`` (``u_n = difference(q_n, q_n+1)``: the
  damping force ``-C u_n/h`` at the step's velocity times h/2), which depend on both nodes
  of the step and are therefore carried *inside* ``d1``/``d2`` (and ``d12_increment``):
  ``d1 = D1 L_d + f-``, ``d2 = D2 L_d + f+``. Every user of ``d1``/``d2`` (the integrator,
  the DMOCC rows, the momenta, the verification) gets them without change; without
  damping they are the literal slot derivatives;
* the forced discrete Euler-Lagrange residual (eq. 8)
  ``D2 L_d(q_{n-1}, q_n) + D1 L_d(q_n, q_{n+1}) + h Q(q_n)``;
* the discrete Legendre transforms (momenta in the tangent space at a node)
  ``p-_n = -D1 L_d(q_n, q_{n+1}) - h/2 Q_n`` and ``p+_{n+1} = D2 L_d(q_n, q_{n+1}) + h/2 Q_{n+1}``
  (the DEL equation says ``p+_n = p-_n``);
* the muscle equations per node: force balance (13) in implicit form and the trapezoidal
  rule (22), scaled to O(1) (by F_im and by |v_max|);
* the balance quantities of the discrete momentum maps: for a spherical joint on the
  fixed base with world rotation R, the angular momentum about its centre is ``R p_j``
  (p_j: the joint's three momentum components), the moment of the muscle forces is
  ``R Q_j`` and the moment of gravity ``-R dV/du_j``.

Contact
-------
Contact forces (:class:`~musclefinger.contact.ContactSet`: a smooth Hunt-Crossley law
with regularised friction) depend on the configuration and the velocity. They are the
discrete forcing of each step, evaluated at its midpoint ``q_m`` with the step's velocity
``u/h``: ``f-_n . dq_n + f+_n . dq_n+1 = h Q_c(q_m, u/h) . dq_m`` (the virtual work of the
midpoint force over the step; ``f- = f+ = h Q_c/2`` on a vector space, and through the
same Lie-group blocks as ``a = dL/dq`` otherwise, :meth:`DiscreteMechanics.increment_sx`),
carried inside ``d1``/``d2`` like the damping forces, so the integrator, the DMOCC rows
and the momenta get them without change. The step is implicit in the contact force (the
midpoint rule for the contact's stiffness and damping: no explicit step limit from the
contact stiffness). A contact's two forces are equal, opposite and act at one point, so
their virtual work under a rigid motion of the whole system vanishes at ``q_m``, and the
midpoint of a rigidly moved step is the moved midpoint: the discrete momentum maps of
the whole system (hand plus objects) keep their balance to round-off. The work of the
contacts over a step is ``Q_c . u`` and the impulse of their moment about the balance
point ``h`` times the moment of ``Q_c`` at ``q_m``.

The constraint forces of the joints never appear: the minimal coordinates of the
Lie group carry them (the discrete null-space method of eq. 9-10, with the null-space
basis given by ``integrate``).

Increment form (what the integrator iterates on)
------------------------------------------------
``d1``/``d2`` are the literal definitions above: they take ``q1`` and recover the increment
with the group logarithm. The integrator's unknown *is* the increment ``u``
(``q1 = integrate(q0, u)``), so :attr:`DiscreteMechanics.d12_increment` evaluates both
slot derivatives from ``(q0, u)`` in closed form, with no logarithm and one kinematic pass
at the midpoint ``qm = integrate(q0, u/2)``: with ``a = dL/dq`` (tangent derivative at
``qm``, velocity fixed) and ``b = dL/dv`` at ``(qm, u/h)``, joint by joint

* vector-space joints (revolute, prismatic, translation) and SO(2):
  ``D1 = h a/2 - b``, ``D2 = h a/2 + b``;
* spherical joints (SO(3), body tangent): ``D1 = h B1^T a + A1^T b`` and
  ``D2 = h B2^T a + A2^T b`` with ``A1 = -Jl^-1(u)``, ``B1 = R(u/2)^T - Jr(u/2) Jl^-1(u)/2``,
  ``A2 = Jr^-1(u)``, ``B2 = Jr(u/2) Jr^-1(u)/2`` (``Jr``, ``Jl`` the right and left
  Jacobians of the exponential: the derivatives of ``difference`` and ``interpolate``
  under a perturbation of one node).

It equals ``d1(q0, integrate(q0, u))`` and ``d2(...)`` to round-off for ``|u| < pi`` per
spherical joint (the tests check it) at 40 % of the cost of ``d1`` and ``d2`` together
(finger: 860 against 2200 SX instructions), and is more accurate for tiny increments (no
logarithm of a rounded quaternion). The free flyer (SE(3), tangent ``[linear; angular]``)
takes the same blocks with SE(3)'s 6x6 Jacobians and adjoint (:func:`_se3_increment`):
its integrator step drops from about 40k to 26k SX instructions on a three-body model
with a free root (what remains grows with nv^2, the step's dense Newton Jacobian: the
same bodies on a fixed root, 4 instead of 10 degrees of freedom, take 4.8k). Models with
planar joints use the literal definitions.

The muscles' generalised force is evaluated the same way, as the tangent gradient
``Q = -d/de (F . l_MTC(integrate(q, e)))`` with F held fixed, one reverse sweep through
the path kinematics.

Elastic elements (:data:`ELASTIC_FORMS`)
----------------------------------------
In the paper's form (``"forcing"``) the MTC force ``F_SEC(l_MTC(q_n) - dl_CC(n) - l_m)``
enters at the nodes as the trapezoidal discrete forces, which for the stiff tendon mode
is the Stormer-Verlet recursion: stable only for ``omega h < 2`` (about 0.65 ms on the
finger). In the ``"potential"`` form the muscle is a system of its own: the CC elongation
``dl`` is a massless coordinate, the SEC and PEC are springs with the potentials
``V_SEC(l_MTC(q) - dl - l_m)`` and ``V_PEC(dl + l_m - l_mslack)``
(:func:`~musclefinger.muscles.hill.sec_energy`, :func:`~musclefinger.muscles.hill.pec_energy`),
and the CC force ``A F_im f_l f_v`` is the applied force on ``dl``. Both springs sit inside
the midpoint discrete Lagrangian like gravity,

    ``L_d = h [T(q_m, u/h) - V(q_m) - V_SEC(l_MTC(q_m) - dl_m - l_m) - V_PEC(dl_m ...)]``,

``q_m = integrate(q_0, u/2)``, ``dl_m = (dl_0 + dl_1)/2``, with the CC force at the
interval's midpoint as the discrete forcing of ``dl``, ``f-_dl = f+_dl = -h/2 F_CC``. Its
slot derivatives in ``q`` are those above with the muscles' generalised force at the
midpoint, ``Q_m = -(dl_MTC/du)^T F_SEC(...)`` at ``(q_m, dl_m)``, added to ``a = dL/dq``
(:meth:`DiscreteMechanics.increment_sx` with ``midpoint_force``); those in ``dl`` are
``h/2 (F_SEC - F_PEC)`` at the midpoint. A massless coordinate's discrete momentum
``D2 L_d + f+`` vanishes on every interval, which is the force balance (13) at the
interval's midpoint with the CC velocity of the interval (the implicit midpoint rule for
the CC's first-order equation, :attr:`DiscreteMechanics.midpoint_balance`):

    ``F_SEC(l_MTC(q_m) - dl_m - l_m) - F_PEC(dl_m ...) = A_m F_im f_l(dl_m) f_v((dl_1 - dl_0)/h)``,

``A_m = (A_0 + A_1)/2``. On a linear spring this is the recursion
``m (q2 - 2 q1 + q0)/h^2 = -k (q0 + 2 q1 + q2)/4``, whose eigenvalues lie on the unit
circle for every h; with the CC's damping they lie inside it. The discrete momentum of a
node has no muscle term (``p+_1 = D2 L_d``), the energy of the system includes the springs'
(``T + V + V_SEC + V_PEC``), the muscles' work is the CC's, ``-F_CC,m (dl_1 - dl_0)``, and
the impulse of their moment about the balance point is ``h`` times the moment of ``Q_m``
(a rotation about the balance point changes the springs' energy through ``q_m`` only and
leaves ``dl`` alone, so the discrete momentum map changes by exactly that impulse, as it
does by gravity's).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..contact.geometry import ContactSet
from ..errors import ParameterError
from ..lie import (
    BETA,
    COS,
    COSC,
    SINC,
    SINCC,
    SMALL,
    first_order_normalize,
    quaternion_product,
    quaternion_to_matrix,
    safe_sqrt,
    series,
)
from ..muscles.cc_state import force_balance_residual, trapezoidal_residual
from ..muscles.hill import (
    pec_elongation,
    pec_energy,
    pec_force,
    sec_elongation,
    sec_energy,
    sec_force,
)
from ..muscles.path import MuscleSet
from .balance import balance_joint

__all__ = ["DiscreteMechanics", "ELASTIC_FORMS", "INCREMENT_JOINTS"]

#: How the muscles' elastic elements enter the discrete mechanics (module docstring,
#: "Elastic elements"): ``"forcing"``, the paper's (the MTC force at the nodes, the
#: trapezoidal discrete forces ``f-_n = f+_n = h/2 Q_n``), and ``"potential"`` (the SEC and
#: PEC as potentials inside the midpoint discrete Lagrangian, the CC force as the discrete
#: forcing of the interval).
ELASTIC_FORMS = ("forcing", "potential")


#: Joint kinds for which :attr:`DiscreteMechanics.d12_increment` has a closed form.
INCREMENT_JOINTS = frozenset({"revolute", "prismatic", "translation", "revolute_unbounded",
                              "spherical", "free_flyer"})


def _skew(w):
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]),
                      ca.horzcat(-w[1], w[0], 0))


def _so3_parts(u):
    """SO(3) pieces of an increment ``u`` (3): half-step quaternion, Jacobians, cos/sin.

    One sqrt, one sin and one cos; every coefficient switches to its Taylor series (those
    of :mod:`musclefinger.symbolic`) below ``|u|^2 = 1e-2``.
    """
    t2 = ca.dot(u, u)
    small = t2 < SMALL
    t = safe_sqrt(t2, small)
    c4 = ca.if_else(small, series(t2 / 16, COS), ca.cos(t / 4))  # cos(|u|/4)
    s4r = ca.if_else(small, 0.25 * series(t2 / 16, SINC), ca.sin(t / 4) / t)  # sin(|u|/4)/|u|
    qh = ca.vertcat(s4r * u, c4)  # exp3(u/2): [sin(|u|/4) u/|u|, cos(|u|/4)]
    s4 = s4r * t  # sin(|u|/4) (only used where not small)
    ch = 1 - 2 * s4 * s4  # cos(|u|/2)
    sh = 2 * s4 * c4  # sin(|u|/2)
    th = t / 2
    a_h = ca.if_else(small, series(t2 / 4, COSC), (1 - ch) / (th * th))  # (1-cos x)/x^2
    b_h = ca.if_else(small, series(t2 / 4, SINCC), (th - sh) / (th * th * th))  # (x-sin x)/x^3
    beta = ca.if_else(small, series(t2, BETA), 1 / t2 - (ch / sh) / (2 * t))
    uh = _skew(u)
    uh2 = ca.mtimes(uh, uh)
    eye = ca.DM.eye(3)
    return {
        "qh": qh, "t2": t2, "small": small, "t": t, "ch": ch, "sh": sh, "uh": uh,
        "jr_half": eye - (0.5 * a_h) * uh + (0.25 * b_h) * uh2,  # Jr(u/2)
        "jr_inv": eye + 0.5 * uh + beta * uh2,  # Jr^-1(u)
        "jl_inv": eye - 0.5 * uh + beta * uh2,  # Jl^-1(u)
        "rot_half": quaternion_to_matrix(qh),  # R(u/2)
    }


def _so3_increment(u):
    """Half-step quaternion and the slot-derivative blocks of a spherical joint.

    Returns ``(qh, A1, B1, A2, B2)``: ``qh = exp3(u/2)`` ([x, y, z, w]) and the 3x3 blocks
    of the module docstring.
    """
    s = _so3_parts(u)
    a1 = -s["jl_inv"]
    b1 = s["rot_half"].T - 0.5 * ca.mtimes(s["jr_half"], s["jl_inv"])
    a2 = s["jr_inv"]
    b2 = 0.5 * ca.mtimes(s["jr_half"], s["jr_inv"])
    return s["qh"], a1, b1, a2, b2


#: Taylor series in x^2 of the coefficients of the SE(3) Jacobians' coupling block:
#: (x - sin x)/x^3, (x^2 + 2 cos x - 2)/(2 x^4), (2x - 3 sin x + x cos x)/(2 x^5).
_Q1 = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880)
_Q2 = (1 / 24, -1 / 720, 1 / 40320, -1 / 3628800)
_Q3 = (1 / 120, -1 / 2520, 1 / 120960, -1 / 9979200)


def _poly(x2, coeffs):
    out = 0
    for c in reversed(coeffs):
        out = out * x2 + c
    return out


def _se3_coupling(rho, phi, x2, small, x, cx, sx):
    """The coupling block Q(rho, phi) of SE(3)'s left Jacobian ``[[Jl, Q], [0, Jl]]``.

    ``Q = rho^/2 + c1 (P R + R P + P R P) + c2 (P P R + R P P - 3 P R P)
    + c3 (P R P P + P P R P)`` with ``P = phi^``, ``R = rho^``, ``x = |phi|``, ``cx, sx``
    its cosine and sine (the closed form of the series of ad-powers; series below
    ``x^2 = SMALL``).
    """
    c1 = ca.if_else(small, _poly(x2, _Q1), (x - sx) / (x2 * x))
    c2 = ca.if_else(small, _poly(x2, _Q2), (x2 + 2 * cx - 2) / (2 * x2 * x2))
    c3 = ca.if_else(small, _poly(x2, _Q3), (2 * x - 3 * sx + x * cx) / (2 * x2 * x2 * x))
    P, R = _skew(phi), _skew(rho)
    PR, RP = ca.mtimes(P, R), ca.mtimes(R, P)
    PRP = ca.mtimes(PR, P)
    return (0.5 * R + c1 * (PR + RP + PRP) + c2 * (ca.mtimes(P, PR) + ca.mtimes(RP, P) - 3 * PRP)
            + c3 * (ca.mtimes(PRP, P) + ca.mtimes(P, PRP)))


def _block2(a, b, d):
    """The 6x6 matrix ``[[a, b], [0, d]]``."""
    return ca.vertcat(ca.horzcat(a, b), ca.horzcat(ca.SX.zeros(3, 3), d))


def _se3_increment(u):
    """Half-step placement and the slot-derivative blocks of a free-flyer joint.

    The free flyer is SE(3) with Pinocchio's conventions (``integrate(q, u) = q exp6(u)``,
    tangent ``[linear; angular]`` in the body frame), so the blocks of the module
    docstring hold with SE(3)'s Jacobians and adjoint: ``A1 = -Jl^-1(u)``,
    ``B1 = Ad(exp(-u/2)) - Jr(u/2) Jl^-1(u)/2``, ``A2 = Jr^-1(u)``,
    ``B2 = Jr(u/2) Jr^-1(u)/2`` (6x6), with ``Jl(u) = [[Jl(phi), Q(rho, phi)], [0, Jl(phi)]]``,
    ``Jr(u) = Jl(-u)`` and ``Ad(R, p) = [[R, p^ R], [0, R]]``. Returns
    ``(ph, qh, A1, B1, A2, B2)`` with ``(ph, qh) = exp6(u/2)``.
    """
    rho, phi = u[:3], u[3:]
    s = _so3_parts(phi)
    t2, small, t, ch, sh = s["t2"], s["small"], s["t"], s["ch"], s["sh"]
    # full angle: cos, sin from the half angle; half angle: its own series switch
    q_full = _se3_coupling(rho, phi, t2, small, t, 1 - 2 * sh * sh, 2 * sh * ch)
    q_full_r = _se3_coupling(-rho, -phi, t2, small, t, 1 - 2 * sh * sh, 2 * sh * ch)
    small_h = t2 / 4 < SMALL
    q_half_r = _se3_coupling(-rho / 2, -phi / 2, t2 / 4, small_h, t / 2, ch, sh)
    jr_inv, jl_inv, jr_half = s["jr_inv"], s["jl_inv"], s["jr_half"]
    jr_inv6 = _block2(jr_inv, -ca.mtimes(jr_inv, ca.mtimes(q_full_r, jr_inv)), jr_inv)
    jl_inv6 = _block2(jl_inv, -ca.mtimes(jl_inv, ca.mtimes(q_full, jl_inv)), jl_inv)
    jr_half6 = _block2(jr_half, q_half_r, jr_half)
    # exp6(u/2): the translation V(phi/2) rho/2 (Pinocchio's exp6), rotation R(u/2)
    rot_h = s["rot_half"]
    ph = _exp6_translation(rho / 2, phi / 2, t2 / 4, small_h, t / 2, ch, sh)
    ad_inv = _block2(rot_h.T, -ca.mtimes(rot_h.T, _skew(ph)), rot_h.T)  # Ad(exp(-u/2))
    a1 = -jl_inv6
    b1 = ad_inv - 0.5 * ca.mtimes(jr_half6, jl_inv6)
    a2 = jr_inv6
    b2 = 0.5 * ca.mtimes(jr_half6, jr_inv6)
    return ph, s["qh"], a1, b1, a2, b2


def _exp6_translation(v, w, x2, small, x, cx, sx):
    """The translation of exp6(v, w): ``v + a w x v + b w x (w x v)`` with
    ``a = (1 - cos x)/x^2``, ``b = (x - sin x)/x^3``, ``x = |w|``."""
    a = ca.if_else(small, series(x2, COSC), (1 - cx) / x2)
    b = ca.if_else(small, series(x2, SINCC), (x - sx) / (x2 * x))
    wxv = ca.cross(w, v)
    return v + a * wxv + b * ca.cross(w, wxv)


@dataclass(frozen=True)
class _Sizes:
    nq: int
    nv: int
    nm: int


class DiscreteMechanics:
    """The discrete Lagrangian, forces, DEL residual and momenta of a model with muscles.

    Parameters
    ----------
    sym:
        The CasADi mirror of the model.
    muscles:
        The muscle set (may be None or empty: then no muscle forces).
    smooth:
        Use the C2-smooth Hill curves (for the optimiser) instead of the published ones.
    passive:
        Passive joint properties (:class:`musclefinger.passive.PassiveJoints`); default
        the muscle set's.
    contacts:
        A :class:`~musclefinger.contact.ContactSet` of the same model, or None (module
        docstring, "Contact").

    All attributes named after equations are ``casadi.Function`` objects (SX), built once.
    """

    def __init__(self, sym, muscles: MuscleSet | None = None, *, smooth: bool = False,
                 passive=None, contacts: ContactSet | None = None) -> None:
        self.sym = sym
        self.muscles = muscles
        self.smooth = smooth
        if contacts is not None and not isinstance(contacts, ContactSet):
            raise ParameterError("contacts must be a ContactSet or None", field="contacts",
                                 value=type(contacts).__name__,
                                 valid="ContactSet(model, [ContactPair(...), ...])")
        #: the contact pairs (:class:`~musclefinger.contact.ContactSet`), or None
        self.contacts = contacts if contacts is not None and len(contacts) else None
        #: ``(q, v) -> Q`` [N m or N]: the contacts' generalised force, or None
        self.contact_force = (self.contacts.functions(sym)[0] if self.contacts is not None
                              else None)
        nq, nv = sym.nq, sym.nv
        #: passive joint properties (:class:`musclefinger.passive.PassiveJoints`): given,
        #: else the muscle set's, else none
        self.passive = passive if passive is not None else getattr(muscles, "passive", None)
        pj = self.passive
        self.damping = (ca.DM(pj.damping_matrix()) if pj is not None and pj.damped
                        else None)

        def passive_energy(qq):
            return pj.potential_sx(qq) if pj is not None and pj.elastic else 0

        def damping_force(uu):
            """Discrete damping force of a step, f-_n = f+_n = -C u/2 (module docstring)."""
            return -0.5 * ca.mtimes(self.damping, uu) if self.damping is not None \
                else ca.SX.zeros(nv)

        self._passive_energy = passive_energy
        self.damping_force_sx = damping_force
        nm = len(muscles) if muscles is not None else 0
        self.sizes = _Sizes(nq, nv, nm)
        q0, q1, q2 = (ca.SX.sym(n, nq) for n in ("q0", "q1", "q2"))
        h = ca.SX.sym("h")
        e = ca.SX.sym("e", nv)
        zero = ca.DM.zeros(nv)

        def lagrangian_d(qa, qb):
            qm = sym.interpolate(qa, qb, 0.5)
            vm = sym.difference(qa, qb) / h
            return h * (sym.kinetic_energy(qm, vm) - sym.potential_energy(qm)
                        - passive_energy(qm))

        ld = lagrangian_d(q0, q1)
        # slot derivatives of L_d plus the step's discrete damping forces (module docstring)
        fd = damping_force(sym.difference(q0, q1))
        d1 = ca.substitute(ca.gradient(lagrangian_d(sym.integrate(q0, e), q1), e), e, zero) + fd
        d2 = ca.substitute(ca.gradient(lagrangian_d(q0, sym.integrate(q1, e)), e), e, zero) + fd
        if self.contact_force is not None:  # the contacts' discrete forcing (module docstring)
            qm_c = sym.interpolate(q0, q1, 0.5)
            fc1, fc2 = self._midpoint_forcing(
                q0, q1, self.contact_force(qm_c, sym.difference(q0, q1) / h), h)
            d1, d2 = d1 + fc1, d2 + fc2
        self.discrete_lagrangian = ca.Function("Ld", [q0, q1, h], [ld], ["q0", "q1", "h"], ["Ld"])
        self.d1 = ca.Function("D1Ld", [q0, q1, h], [d1], ["q0", "q1", "h"], ["D1"])
        self.d2 = ca.Function("D2Ld", [q0, q1, h], [d2], ["q0", "q1", "h"], ["D2"])

        # -- muscles -----------------------------------------------------------------------
        q = ca.SX.sym("q", nq)
        dl = ca.SX.sym("dl_cc", nm)
        vcc = ca.SX.sym("v_cc", nm)
        act = ca.SX.sym("a", nm)
        if nm:
            smu = muscles.with_symbolic(sym)
            l_mtc = smu.lengths(q)
            tension = self._tensions(l_mtc, dl)
            # Q = -(dl/du)^T F, one reverse sweep (SymbolicMuscles.generalized_force)
            self._force_map = smu.generalized_force
            gen_force = self._force_map(q, tension)
            fb = ca.vertcat(*[
                force_balance_residual(l_mtc[k], dl[k], vcc[k], act[k], m.hill, smooth,
                                       regularize=True)
                for k, m in enumerate(muscles.muscles)
            ])
            dl0, dl1, v0, v1 = (ca.SX.sym(n, nm) for n in ("dl0", "dl1", "v0", "v1"))
            tr = ca.vertcat(*[
                trapezoidal_residual(dl0[k], dl1[k], v0[k], v1[k], h,
                                     scale_m_s=abs(m.hill.v_max_m_s))
                for k, m in enumerate(muscles.muscles)
            ])
            self.muscle_lengths = smu.lengths
            self.muscle_symbolic = smu
        else:
            l_mtc = ca.SX.zeros(0)
            tension = ca.SX.zeros(0)
            gen_force = ca.SX.zeros(nv)
            fb = ca.SX.zeros(0)
            dl0, dl1, v0, v1 = (ca.SX.sym(n, 0) for n in ("dl0", "dl1", "v0", "v1"))
            tr = ca.SX.zeros(0)
            self.muscle_lengths = ca.Function("muscle_lengths", [q], [l_mtc])
            self.muscle_symbolic = None
            fsym = ca.SX.sym("f", 0)
            self._force_map = ca.Function("muscle_generalized_force", [q, fsym],
                                          [ca.SX.zeros(nv)], ["q", "f"], ["Q"])
        #: ``(q, F) -> Q``: the generalised force of muscle tensions F [N] at q [N m]
        self.muscle_force_map = self._force_map
        self.tension = ca.Function("tension", [q, dl], [tension], ["q", "dl_cc"], ["F"])
        self.generalized_force = ca.Function("Q", [q, dl], [gen_force], ["q", "dl_cc"], ["Q"])
        self.force_balance = ca.Function("force_balance", [q, dl, vcc, act], [fb],
                                         ["q", "dl_cc", "v_cc", "a"], ["r13"])
        self.trapezoid = ca.Function("trapezoid", [dl0, dl1, v0, v1, h], [tr],
                                     ["dl0", "dl1", "v0", "v1", "h"], ["r22"])

        # -- forced DEL and momenta --------------------------------------------------------
        dla, dlb = ca.SX.sym("dla", nm), ca.SX.sym("dlb", nm)
        qf0 = self.generalized_force(q0, dla)
        qf1 = self.generalized_force(q1, dlb)
        self.momentum_left = ca.Function(
            "p_minus", [q0, q1, dla, h], [-self.d1(q0, q1, h) - 0.5 * h * qf0],
            ["q0", "q1", "dl_cc0", "h"], ["p0"])
        self.momentum_right = ca.Function(
            "p_plus", [q0, q1, dlb, h], [self.d2(q0, q1, h) + 0.5 * h * qf1],
            ["q0", "q1", "dl_cc1", "h"], ["p1"])
        self.del_residual = ca.Function(
            "del", [q0, q1, q2, dla, h],
            [self.d2(q0, q1, h) + self.d1(q1, q2, h) + h * self.generalized_force(q1, dla)],
            ["q_prev", "q", "q_next", "dl_cc", "h"], ["r8"])

        # -- increment form of the slot derivatives (see the module docstring) -------------
        v = ca.SX.sym("v", nv)
        qp = sym.perturb_sx(q, e)
        lag = sym.kinetic_energy_sx(qp, v) - sym.potential_energy_sx(qp) - passive_energy(qp)
        grad = ca.substitute(ca.gradient(lag, ca.vertcat(e, v)), e, zero)
        self.lagrangian_gradient = ca.Function(
            "lagrangian_gradient", [q, v], [grad[:nv], grad[nv:], ca.jacobian(grad[nv:], v)],
            ["q", "v"], ["dL_dq", "dL_dv", "M"])
        self.increment_form = all(j.kind in INCREMENT_JOINTS for j in sym.joints)
        u = ca.SX.sym("u", nv)
        d1u, d2u, _, _ = self.increment_sx(q0, u, h)
        self.d12_increment = ca.Function("D12Ld_increment", [q0, u, h], [d1u, d2u],
                                         ["q0", "u", "h"], ["D1", "D2"])

        #: ``q -> V`` [J]: the potential energy, gravity plus the passive elastic part
        self.potential_energy = ca.Function(
            "potential_energy", [q], [sym.potential_energy_sx(q) + passive_energy(q)],
            ["q"], ["V"])

        # -- balance quantities (discrete momentum maps) -----------------------------------
        self.balance_joint = balance_joint(_ModelView(sym.model))
        self._build_balance(q0, q1, h, dla, dlb)

    # ----------------------------------------------------------------------------------
    def _build_balance(self, q0, q1, h, dla, dlb) -> None:
        sym = self.sym
        nv = self.sizes.nv
        p = ca.SX.sym("p", nv)
        q = ca.SX.sym("q", self.sizes.nq)
        e = ca.SX.sym("e", nv)
        dl = ca.SX.sym("dl", self.sizes.nm)
        j = self.balance_joint
        if j is None:
            self.angular_momentum = None
            self.moment_increment = None
            return
        mdl = sym.model
        sl = slice(mdl.joints[j].idx_v, mdl.joints[j].idx_v + 3)
        self._balance_slice = sl
        placement = sym.frame_placement(mdl.names[j])
        rot, centre = placement(q)

        def rot_of(qq):
            return placement(qq)[0]

        self.balance_point = ca.Function("balance_point", [q], [centre])
        self.angular_momentum = ca.Function("angular_momentum", [q, p], [ca.mtimes(rot, p[sl])],
                                            ["q", "p"], ["L"])
        grad_v = ca.substitute(ca.gradient(self.potential_energy(sym.integrate(q, e)), e), e,
                               ca.DM.zeros(nv))
        gravity_moment = ca.Function("gravity_moment", [q], [-ca.mtimes(rot, grad_v[sl])])
        muscle_moment = ca.Function(
            "muscle_moment", [q, dl], [ca.mtimes(rot, self.generalized_force(q, dl)[sl])])
        qm = sym.interpolate(q0, q1, 0.5)
        fd = self.damping_force_sx(sym.difference(q0, q1))
        inc = (h * gravity_moment(qm)
               + 0.5 * h * (muscle_moment(q0, dla) + muscle_moment(q1, dlb))
               + ca.mtimes(rot_of(q0), fd[sl]) + ca.mtimes(rot_of(q1), fd[sl]))
        if self.contact_force is not None:  # the contacts' moment on the subtree, midpoint
            inc = inc + h * ca.mtimes(rot_of(qm), self.contact_force(
                qm, sym.difference(q0, q1) / h)[sl])
        self.moment_increment = ca.Function(
            "angular_impulse_increment", [q0, q1, dla, dlb, h], [inc],
            ["q0", "q1", "dl_cc0", "dl_cc1", "h"], ["dI"])
        self.gravity_moment = gravity_moment
        self.muscle_moment = muscle_moment

    # ----------------------------------------------------------------------------------
    def increment_sx(self, q0, u, h, midpoint_force=None):
        """Slot derivatives of L_d(q0, integrate(q0, u)) as SX expressions of the increment.

        Returns ``(D1, D2, qm, M)``: the two slot derivatives, the midpoint configuration
        ``qm = integrate(q0, u/2)`` and the mass matrix there (the leading part of
        ``dD1/du = -M/h + O(1)``, which the integrator's Newton iteration uses).
        Closed form (see the module docstring) when every joint is in
        :data:`INCREMENT_JOINTS`, else the literal ``d1``/``d2`` at ``integrate(q0, u)``.

        ``midpoint_force``: None, or ``qm -> f`` (nv), a generalised force at the midpoint
        that is minus the tangent gradient of a potential inside ``L_d`` (the muscles'
        springs of the ``"potential"`` form, module docstring); it is added to
        ``a = dL/dq``, so the slot derivatives are those of ``L_d`` with that potential.
        """
        sym = self.sym
        if not self.increment_form:
            q1 = sym.integrate_sx(q0, u)
            qm = sym.interpolate_sx(q0, q1, 0.5)
            d1, d2 = self.d1(q0, q1, h), self.d2(q0, q1, h)  # with the contacts' forcing
            if midpoint_force is not None:
                f1, f2 = self._midpoint_forcing(q0, q1, midpoint_force(qm), h)
                d1, d2 = d1 + f1, d2 + f2
            return d1, d2, qm, sym.mass_matrix_sx(qm)
        qm, blocks = self._midpoint_blocks(q0, u)
        a, b, mass = self.lagrangian_gradient(qm, u / h)
        if midpoint_force is not None:
            a = a + midpoint_force(qm)
        if self.contact_force is not None:
            a = a + self.contact_force(qm, u / h)
        d1, d2 = [], []
        for j in sym.joints:
            sv = slice(j.idx_v, j.idx_v + j.nv)
            aj, bj = a[sv], b[sv]
            if j.index in blocks:
                a1, b1, a2, b2 = blocks[j.index]
                d1.append(h * ca.mtimes(b1.T, aj) + ca.mtimes(a1.T, bj))
                d2.append(h * ca.mtimes(b2.T, aj) + ca.mtimes(a2.T, bj))
            else:
                d1.append(0.5 * h * aj - bj)
                d2.append(0.5 * h * aj + bj)
        fd = self.damping_force_sx(u)
        return ca.vertcat(*d1) + fd, ca.vertcat(*d2) + fd, qm, mass

    def _midpoint_forcing(self, q0, q1, f, h):
        """``(f-, f+)``: the discrete forces of a generalised force ``f`` (nv) acting at the
        midpoint of the step ``q0 -> q1`` for its duration ``h``.

        The virtual work ``h f . dqm``, ``qm = interpolate(q0, q1, 1/2)``, under a
        perturbation of each node with ``f`` held fixed (so it serves forces that are no
        potential's gradient as well): ``f- = h d/de (f . difference(qm, qm(q0 + e, q1)))``
        at ``e = 0``, and ``f+`` likewise. For a vector space ``f- = f+ = h f / 2``.
        """
        sym = self.sym
        qm = sym.interpolate_sx(q0, q1, 0.5)
        e = ca.SX.sym("e_mid", self.sizes.nv)
        zero = ca.DM.zeros(self.sizes.nv)
        work_a = ca.dot(f, sym.difference_sx(
            qm, sym.interpolate_sx(sym.integrate_sx(q0, e), q1, 0.5)))
        work_b = ca.dot(f, sym.difference_sx(
            qm, sym.interpolate_sx(q0, sym.integrate_sx(q1, e), 0.5)))
        return (h * ca.substitute(ca.gradient(work_a, e), e, zero),
                h * ca.substitute(ca.gradient(work_b, e), e, zero))

    def contact_force_sx(self, q0, u, h):
        """The contacts' generalised force [N m or N] at the midpoint of the step ``(q0, u)``
        with the step's velocity ``u/h`` (zero without contacts)."""
        if self.contact_force is None:
            return ca.SX.zeros(self.sizes.nv)
        return self.contact_force(self.midpoint_sx(q0, u), u / h)

    def midpoint_sx(self, q0, u):
        """The midpoint ``qm = integrate(q0, u/2)`` of a step, as :meth:`increment_sx` has it."""
        if not self.increment_form:
            return self.sym.interpolate_sx(q0, self.sym.integrate_sx(q0, u), 0.5)
        return self._midpoint_blocks(q0, u)[0]

    def _midpoint_blocks(self, q0, u):
        """``(qm, blocks)``: the midpoint and the Lie-group blocks of :meth:`increment_sx`."""
        sym = self.sym
        half = sym.integrate_sx(q0, u / 2)
        parts, blocks = [], {}
        for j in sym.joints:
            sq = slice(j.idx_q, j.idx_q + j.nq)
            if j.kind == "spherical":
                sv = slice(j.idx_v, j.idx_v + j.nv)
                qh, *blk = _so3_increment(u[sv])
                blocks[j.index] = blk
                parts.append(first_order_normalize(quaternion_product(q0[sq], qh)))
            elif j.kind == "free_flyer":
                sv = slice(j.idx_v, j.idx_v + j.nv)
                ph, qh, *blk = _se3_increment(u[sv])
                blocks[j.index] = blk
                p0, quat0 = q0[j.idx_q:j.idx_q + 3], q0[j.idx_q + 3:j.idx_q + 7]
                parts.append(p0 + ca.mtimes(quaternion_to_matrix(quat0), ph))
                parts.append(first_order_normalize(quaternion_product(quat0, qh)))
            else:
                parts.append(half[sq])
        return (ca.vertcat(*parts) if parts else half), blocks

    # -- the "potential" form of the elastic elements (module docstring) ------------------
    def midpoint_force_sx(self, qm, dl0, dl1):
        """``Q_m`` [N m]: the muscles' generalised force at a step's midpoint, potential form.

        Minus the tangent gradient of the springs' potential at ``qm`` with the CC
        elongation ``dl_m = (dl0 + dl1)/2``: ``-(dl_MTC/du)^T F_SEC(l_MTC(qm) - dl_m - l_m)``.
        """
        return self.muscle_state_sx(qm, 0.5 * (dl0 + dl1))[2]

    def midpoint_balance_sx(self, qm, dl0, dl1, a0, a1, h, velocity=None):
        """Force balance (13) at a step's midpoint, potential form, scaled by F_im [-].

        ``F_SEC - F_PEC - A_m F_im f_l(dl_m) f_v((dl1 - dl0)/h)`` at ``l_MTC(qm)``,
        ``dl_m = (dl0 + dl1)/2``, ``A_m = (a0 + a1)/2`` (regularised as the node-wise
        balance, :func:`~musclefinger.muscles.cc_state.force_balance_residual`);
        ``velocity``: the interval's CC velocity [m/s] where it is a variable of its own
        (the DMOCC's, tied to ``(dl1 - dl0)/h`` by a constraint), else computed.
        """
        if not self.sizes.nm:
            return ca.SX.zeros(0)
        lengths = self.muscle_lengths(qm)
        dlm, am = 0.5 * (dl0 + dl1), 0.5 * (a0 + a1)
        vel = (dl1 - dl0) / h if velocity is None else velocity
        return ca.vertcat(*[
            force_balance_residual(lengths[k], dlm[k], vel[k], am[k], m.hill, self.smooth,
                                   regularize=True)
            for k, m in enumerate(self.muscles.muscles)])

    def elastic_energy_sx(self, q, dl):
        """``sum V_SEC + V_PEC`` [J]: the energy stored in the muscles' springs (eq. 15-17)."""
        if not self.sizes.nm:
            return 0
        lengths = self.muscle_lengths(q)
        return sum(sec_energy(sec_elongation(lengths[k], dl[k], m.hill), m.hill, self.smooth)
                   + pec_energy(pec_elongation(dl[k], m.hill), m.hill, self.smooth)
                   for k, m in enumerate(self.muscles.muscles))

    def cc_work_sx(self, qm, dl0, dl1):
        """Work of the CC forces over a step, potential form [J]: ``-sum F_CC,m (dl1 - dl0)``.

        ``F_CC,m = F_SEC - F_PEC`` at the midpoint (equal to ``A_m F_im f_l f_v`` where the
        midpoint balance holds); positive while the CCs shorten under tension.
        """
        if not self.sizes.nm:
            return 0
        lengths = self.muscle_lengths(qm)
        dlm = 0.5 * (dl0 + dl1)
        return -sum((sec_force(sec_elongation(lengths[k], dlm[k], m.hill), m.hill, self.smooth)
                     - pec_force(pec_elongation(dlm[k], m.hill), m.hill, self.smooth))
                    * (dl1[k] - dl0[k]) for k, m in enumerate(self.muscles.muscles))

    @cached_property
    def elastic(self) -> dict[str, ca.Function]:
        """The potential form's functions of two nodes, built on first use.

        ``d12(q0, q1, dl0, dl1, h) -> (D1, D2)``: the slot derivatives of ``L_d`` with the
        springs inside (and the step's damping forces, as ``d1``/``d2``);
        ``left``, ``right`` ``(q0, q1, dl0, dl1, h)``: the discrete Legendre transforms
        ``p-_0 = -D1`` and ``p+_1 = D2`` (no nodal muscle force; applied torques add their
        trapezoidal ``h/2 tau`` as in the forcing form);
        ``balance(q0, q1, dl0, dl1, a0, a1, h) -> r``: the midpoint force balance
        (:meth:`midpoint_balance_sx`); ``energy(q, dl) -> V_el`` [J]; ``work(q0, q1, dl0,
        dl1) -> W_CC`` [J]; ``impulse(q0, q1, dl0, dl1, h) -> dI`` [N m s]: the step's
        angular impulse of gravity, the springs and the damping about the balance point
        (world frame; None without a balance joint).
        """
        nq, nm = self.sizes.nq, self.sizes.nm
        sym = self.sym
        q0, q1, q = (ca.SX.sym(n, nq) for n in ("q0", "q1", "q"))
        dl0, dl1, dl = (ca.SX.sym(n, nm) for n in ("dl0", "dl1", "dl"))
        a0, a1 = ca.SX.sym("a0", nm), ca.SX.sym("a1", nm)
        h = ca.SX.sym("h")
        u = sym.difference_sx(q0, q1)

        def force(qm):
            return self.midpoint_force_sx(qm, dl0, dl1)

        d1, d2, qm, _ = self.increment_sx(q0, u, h, midpoint_force=force if nm else None)
        out = {
            "d12": ca.Function("D12Ld_elastic", [q0, q1, dl0, dl1, h], [d1, d2],
                               ["q0", "q1", "dl_cc0", "dl_cc1", "h"], ["D1", "D2"]),
            "balance": ca.Function(
                "midpoint_balance", [q0, q1, dl0, dl1, a0, a1, h],
                [self.midpoint_balance_sx(qm, dl0, dl1, a0, a1, h)],
                ["q0", "q1", "dl_cc0", "dl_cc1", "a0", "a1", "h"], ["r13"]),
            "energy": ca.Function("elastic_energy", [q, dl], [self.elastic_energy_sx(q, dl)],
                                  ["q", "dl_cc"], ["V"]),
            "work": ca.Function("cc_work", [q0, q1, dl0, dl1],
                                [self.cc_work_sx(qm, dl0, dl1)],
                                ["q0", "q1", "dl_cc0", "dl_cc1"], ["W"]),
            "left": ca.Function("p_minus_elastic", [q0, q1, dl0, dl1, h], [-d1],
                                ["q0", "q1", "dl_cc0", "dl_cc1", "h"], ["p0"]),
            "right": ca.Function("p_plus_elastic", [q0, q1, dl0, dl1, h], [d2],
                                 ["q0", "q1", "dl_cc0", "dl_cc1", "h"], ["p1"]),
            "impulse": None,
        }
        if self.angular_momentum is not None:
            sl = self._balance_slice
            fd = self.damping_force_sx(u)
            rot0 = sym.frame_placement(sym.model.names[self.balance_joint])(q0)[0]
            rot1 = sym.frame_placement(sym.model.names[self.balance_joint])(q1)[0]
            inc = (h * self.gravity_moment(qm) + h * self.muscle_moment(qm, 0.5 * (dl0 + dl1))
                   + ca.mtimes(rot0, fd[sl]) + ca.mtimes(rot1, fd[sl]))
            if self.contact_force is not None:
                rot_m = sym.frame_placement(sym.model.names[self.balance_joint])(qm)[0]
                inc = inc + h * ca.mtimes(rot_m, self.contact_force(qm, u / h)[sl])
            out["impulse"] = ca.Function("angular_impulse_elastic", [q0, q1, dl0, dl1, h],
                                         [inc], ["q0", "q1", "dl_cc0", "dl_cc1", "h"], ["dI"])
        return out

    def muscle_state_sx(self, q, dl):
        """``(l_MTC, F_MTC, Q)`` at configuration ``q`` and CC elongations ``dl`` (SX)."""
        if not self.sizes.nm:
            return ca.SX.zeros(0), ca.SX.zeros(0), ca.SX.zeros(self.sizes.nv)
        l_mtc = self.muscle_lengths(q)
        tension = self._tensions(l_mtc, dl)
        return l_mtc, tension, self._force_map(q, tension)

    def _tensions(self, l_mtc, dl):
        """MTC forces ``F_SEC(l_MTC - dl_CC - l_m)`` of every muscle (eq. 15-16, 20) [N]."""
        return ca.vertcat(*[
            sec_force(sec_elongation(l_mtc[k], dl[k], m.hill), m.hill, self.smooth)
            for k, m in enumerate(self.muscles.muscles)
        ])

    # ----------------------------------------------------------------------------------
    def work_increment(self, q0: np.ndarray, q1: np.ndarray, dl0: np.ndarray,
                       dl1: np.ndarray, h_s: float | None = None) -> np.ndarray:
        """Discrete work of the muscle and damping forces over each step [J].

        ``(Q_n + Q_{n+1})/2 . u_n - u_n^T C u_n / h`` with ``u_n = difference(q_n, q_{n+1})``:
        the work ``(f-_n + f+_n)/h . u_n`` of the trapezoidal discrete muscle forces and of
        the discrete damping forces ``f-_n = f+_n = -C u_n/2`` (``h_s``, the step [s], is
        needed only with damping); arrays of nodes (columns) are accepted.
        """
        n = q0.shape[1]
        u = self.sym.difference.map(n)(q0, q1)
        qf0 = self.generalized_force.map(n)(q0, dl0)
        qf1 = self.generalized_force.map(n)(q1, dl1)
        w = ca.sum1(0.5 * (qf0 + qf1) * u)
        if self.damping is not None:
            if h_s is None:
                raise ParameterError("the work of the damping forces needs the step",
                                     field="h_s", value=None, valid="the step h [s]")
            w = w - ca.sum1(u * ca.mtimes(self.damping, u)) / float(h_s)
        return np.asarray(w).reshape(-1)


class _ModelView:
    """Adapter so :func:`balance_joint` accepts a bare ``pinocchio.Model``."""

    def __init__(self, pin_model) -> None:
        self.pin = pin_model
