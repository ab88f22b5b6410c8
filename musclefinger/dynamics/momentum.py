"""Whole-body momenta of a trajectory, each named for what it is (Newton-Euler, world frame).

For the bodies moving with joints 1..njoints-1 of a model (the fixed base excluded) at
configuration q and tangent velocity v:

* :func:`linear_momentum`: ``P = sum_i m_i c_dot_i`` [kg m/s] (= total mass times the
  velocity of the centre of mass);
* :func:`angular_momentum_about`: ``L_O = sum_i (I_i w_i + (c_i - O) x m_i c_dot_i)``
  [N m s] about a fixed world point O (default the world origin);
* :func:`angular_momentum_about_com`: the same about the (moving) centre of mass,
  ``L_G = L_O - (G - O) x P``: Pinocchio's centroidal momentum
  (``pinocchio.computeCentroidalMomentum``, its angular part) is the independent check.

Conservation: with gravity off and no applied forces, P and L_O are conserved for a
free-floating model; with a fixed base the reactions at the base change both, except the
component of L about a point of a fixed spherical joint, which is what
:attr:`Trajectory.angular_momentum` holds (the angular momentum of the subtree of the first
spherical joint on the base, about its centre; eq. 4, 23).

These are computed here from the body inertias and the spatial velocities of Pinocchio's
forward kinematics, independently of the integrators' discrete momenta.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["centre_of_mass", "linear_momentum", "angular_momentum_about",
           "angular_momentum_about_com", "spatial_momentum"]


def _nodes(model, q, v):
    mdl = model.pin if hasattr(model, "pin") else model
    q = np.atleast_2d(np.asarray(q, dtype=float))
    v = np.atleast_2d(np.asarray(v, dtype=float))
    return mdl, q, v


def spatial_momentum(model, q, v) -> tuple[np.ndarray, np.ndarray]:
    """``(P, L_O)`` at every node: linear momentum [kg m/s] and angular momentum about the
    world origin [N m s], world frame, shapes (N, 3). ``q`` (N, nq), ``v`` (N, nv)."""
    mdl, q, v = _nodes(model, q, v)
    data = mdl.createData()
    lin = np.empty((q.shape[0], 3))
    ang = np.empty((q.shape[0], 3))
    for n in range(q.shape[0]):
        pin.forwardKinematics(mdl, data, q[n], v[n])
        h = pin.Force.Zero()
        for i in range(1, mdl.njoints):
            h += data.oMi[i].act(mdl.inertias[i] * data.v[i])
        lin[n], ang[n] = h.linear, h.angular
    return lin, ang


def centre_of_mass(model, q) -> np.ndarray:
    """Centre of mass of the moving bodies at every node [m], shape (N, 3)."""
    mdl, q, _ = _nodes(model, q, np.zeros((1, 1)))
    data = mdl.createData()
    out = np.empty((q.shape[0], 3))
    for n in range(q.shape[0]):
        pin.forwardKinematics(mdl, data, q[n])
        mass, first = 0.0, np.zeros(3)
        for i in range(1, mdl.njoints):
            m = mdl.inertias[i].mass
            mass += m
            first += m * data.oMi[i].act(mdl.inertias[i].lever)
        out[n] = first / mass if mass > 0 else np.nan
    return out


def linear_momentum(model, q, v) -> np.ndarray:
    """Linear momentum of the moving bodies, world frame [kg m/s], shape (N, 3)."""
    return spatial_momentum(model, q, v)[0]


def angular_momentum_about(model, q, v, point_m=None) -> np.ndarray:
    """Angular momentum of the moving bodies about a fixed world point [N m s], (N, 3).

    ``point_m``: (3,) or (N, 3) [m]; default the world origin.
    """
    lin, ang = spatial_momentum(model, q, v)
    if point_m is None:
        return ang
    c = np.broadcast_to(np.asarray(point_m, dtype=float), lin.shape)
    return ang - np.cross(c, lin)


def angular_momentum_about_com(model, q, v) -> np.ndarray:
    """Angular momentum of the moving bodies about their centre of mass [N m s], (N, 3)."""
    return angular_momentum_about(model, q, v, centre_of_mass(model, q))
