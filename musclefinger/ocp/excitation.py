"""Excitations as the controls of the DMOCC: first-order excitation-activation dynamics.

One job: what ``MuscleOptions(activation_dynamics=True)`` adds to a transcription, its
start point and its verification.

With it, each muscle has an excitation ``e_n in [A0, 1]`` at every node beside its
activation ``a_n`` (both dimensionless, unscaled, the variables ``exc`` and ``act`` of the
node layout), and the activation follows the excitation by De Groote et al. (2016)'s
dynamics (:mod:`musclefinger.muscles.activation_dynamics`):

* on every interval, per muscle,
  ``step_residual(a_n, a_{n+1}, e_n, e_{n+1}, h, p, rule) = 0``
  (:func:`~musclefinger.muscles.activation_dynamics.step_residual`, the problem's
  ``activation_rule`` and the constants of ``MuscleOptions.activation_constants(muscles)``:
  the problem's, else the muscle set's, else the defaults): exactly the equation a
  forward simulation solves on the nodes
  (:meth:`~musclefinger.dynamics.trajectory.ActivationSchedule.from_excitation`),
  so the optimum's activations are the re-simulation's to round-off;
* at the first node the muscle is at rest, ``a_0 = e_0`` (one linear row per muscle).

Both rules are sums of terms of one node each (``a1 - a0 - h g(e1, a1)``, and
``a1 - h/2 g(e1, a1) - (a0 + h/2 g(e0, a0))``), so the family's derivatives are taken of
those terms (:class:`~.transcription.Part`). The residual is dimensionless and of the
size of an activation change, as the other rows of order one. Everything else (the force
balance, the rate limit of eq. (14), every activation objective) keeps acting on the
activation.

The start point (:func:`start_excitation`) takes the guess's activation as the excitation
and integrates the activation from it by the same rule, so the guess satisfies the new
rows exactly (a constant guess, the forward and interpolated ones, is unchanged). The
verification (:func:`activation_dynamics_check`) evaluates the rows on the solution and
re-integrates the activation from the solved excitations on the node grid.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics.trajectory import ActivationSchedule, Trajectory
from ..errors import MuscleFingerError
from ..muscles.activation_dynamics import activation_rate, integrate_activation, step_residual

__all__ = ["add_activation_dynamics", "start_excitation", "activation_dynamics_check",
           "activation_dynamics_residuals", "resimulated_activation"]


def add_activation_dynamics(tr, add, a: dict[str, Any], b: dict[str, Any]) -> None:
    """The rows of the activation dynamics, added through the transcription's ``add``.

    ``a``, ``b``: the unpacked symbols of two consecutive nodes (``act``, ``exc``).
    """
    m = tr.problem.muscle
    p, rule, h, N = m.activation_constants(tr.muscles), m.activation_rule, tr.h_sym, tr.N
    res = step_residual(a["act"], b["act"], a["exc"], b["exc"], h, p, rule)
    # the residual as a term of each node (local node 0 of each part)
    g = activation_rate(a["exc"], a["act"], p)
    if rule == "backward_euler":
        ends = ((0, -a["act"]), (1, a["act"] - h * g))
    else:
        ends = ((0, -a["act"] - 0.5 * h * g), (1, a["act"] - 0.5 * h * g))
    add("activation_dynamics", 2, res, N, 0, 0.0, 0.0, over_horizon=True,
        parts=tuple((o, 1, e) for o, e in ends))
    add("activation_start", 1, a["act"] - a["exc"], 1, 0, 0.0, 0.0, linear=True)


def start_excitation(tr, activation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(excitation, activation) of the start point, rows are nodes: the guess's activation
    (clipped to [A0, 1]) as the excitation, and the activation integrated from it on the
    nodes by the problem's rule from rest (module docstring)."""
    m = tr.problem.muscle
    e = np.clip(np.asarray(activation, dtype=float).reshape(tr.N + 1, tr.nm),
                tr.a0[None, :], 1.0)
    t = tr.h * np.arange(tr.N + 1)
    a = integrate_activation(t, e, e[0], m.activation_constants(tr.muscles), m.activation_rule)
    return e, a


def activation_dynamics_residuals(tr, activation: np.ndarray, excitation: np.ndarray
                                  ) -> np.ndarray:
    """The rows' residuals on a solution ((N, nm) intervals, rows are intervals), numpy."""
    m = tr.problem.muscle
    a, e = np.asarray(activation, dtype=float), np.asarray(excitation, dtype=float)
    return step_residual(a[:-1], a[1:], e[:-1], e[1:], tr.h, m.activation_constants(tr.muscles),
                         m.activation_rule)


def activation_dynamics_check(tr, traj: Trajectory) -> dict:
    """The activation dynamics on a solution: JSON-ready numbers.

    ``activation_dynamics_residual_max``: the largest residual of the interval rows and
    of the start at rest (dimensionless, as in the NLP); ``excitation_bound_violation_max``:
    how far an excitation lies outside [A0, 1] (IPOPT relaxes its bounds by about 1e-8);
    ``resim_activation_gap``: the largest difference between the solved activations and
    those integrated from the solved excitations (clipped to [A0, 1], as a forward
    simulation takes them: an excitation at its bound relaxed by 1e-9 so moves the
    activation by about as much) on the node grid by the same rule
    (:meth:`~musclefinger.dynamics.trajectory.ActivationSchedule.from_excitation`), or None
    where that integration fails (its message in ``resim_activation_message``).
    """
    m = tr.problem.muscle
    a, e = traj.activation, traj.excitation
    res = activation_dynamics_residuals(tr, a, e)
    start = np.abs(a[0] - e[0])
    out: dict[str, Any] = {
        "activation_dynamics_rule": m.activation_rule,
        "activation_dynamics_residual_max": float(max(np.max(np.abs(res), initial=0.0),
                                                      np.max(start, initial=0.0))),
        "excitation_bound_violation_max": float(max(np.max(tr.a0[None, :] - e, initial=0.0),
                                                    np.max(e - 1.0, initial=0.0), 0.0)),
    }
    try:
        sched = resimulated_activation(tr, traj)
    except MuscleFingerError as exc:  # reported, as the re-simulation's failures
        out["resim_activation_gap"] = None
        out["resim_activation_message"] = str(exc)
    else:
        out["resim_activation_gap"] = float(np.max(np.abs(sched.samples - a), initial=0.0))
    return out


def resimulated_activation(tr, traj: Trajectory) -> ActivationSchedule:
    """The activation schedule a forward simulation makes of the solved excitations (on
    the node grid, from rest at the first excitation, by the problem's rule)."""
    m = tr.problem.muscle
    e = np.clip(traj.excitation, tr.a0[None, :], 1.0)
    return ActivationSchedule.from_excitation(traj.t_s, e, tr.muscles.hill,
                                              dynamics=m.activation_constants(tr.muscles),
                                              rule=m.activation_rule)
