"""Inputs of a simulation besides the muscles: joint torques as schedules, and the checks
that turn what a caller passes as a schedule into arrays on the time grid.

Discrete forcing convention (shared by both integrator families and the optimal control)
--------------------------------------------------------------------------------------
A joint torque schedule tau(t) (generalised forces, N m per rotational and N per
translational degree of freedom, in the tangent space of the model's configuration, the
same coordinates as ``pinocchio.rnea``'s output) enters the forced discrete
Euler-Lagrange equation (eq. 6-8) exactly like the muscles' generalised force Q: as the
trapezoidal discrete forces ``f-_n = f+_n = h/2 tau(t_n)``, with tau evaluated at the
nodes. A trajectory whose torques are given at its nodes (``JointTorqueSchedule.sampled``
at the node times) therefore re-simulates to round-off. The classic integrators add
tau(t) to the right-hand side of the ODE, ``M v_dot + b = Q + tau``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..checks import finite_array, piecewise_linear
from ..errors import ParameterError
from .trajectory import ActivationSchedule

__all__ = ["JointTorqueSchedule", "activation_on_grid", "torques_on_grid"]


@dataclass(frozen=True, eq=False)
class JointTorqueSchedule:
    """Generalised joint forces tau(t) per degree of freedom [N m or N], shape (nv,).

    Build with :meth:`constant` or :meth:`sampled` (piecewise linear in time between the
    samples, held at the first/last sample outside them). Pass it as
    ``VariationalIntegrator.run(..., joint_torques=schedule)`` or
    ``simulate_classic(..., joint_torques=schedule)``; its length is checked against the
    model's ``nv`` there. See the module docstring for the discrete forcing convention.
    """

    values: np.ndarray
    t_s: np.ndarray | None = field(default=None)

    @classmethod
    def constant(cls, values_nv: Any) -> JointTorqueSchedule:
        """The same generalised force at every time, ``values_nv`` of shape (nv,)."""
        vals = finite_array(values_nv, "joint_torques", (None,), unit="N m or N",
                            what="one generalised force per degree of freedom:")
        if vals.size == 0:
            raise ParameterError("joint_torques needs at least one value",
                                 field="joint_torques", value="shape (0,)", valid="nv values")
        return cls(vals.copy(), None)

    @classmethod
    def sampled(cls, t_s: Any, values: Any) -> JointTorqueSchedule:
        """Piecewise linear through ``values[k]`` (shape (n, nv)) at the times ``t_s[k]``."""
        t = finite_array(t_s, "joint_torques.t_s", (None,), unit="s")
        if t.size < 1 or np.any(np.diff(t) <= 0):
            raise ParameterError("the sample times of joint_torques must strictly increase",
                                 field="joint_torques.t_s", value=f"{t.size} times",
                                 valid="at least one time, strictly increasing [s]")
        vals = finite_array(values, "joint_torques.values", (t.size, None), unit="N m or N",
                            what=f"one row per sample time ({t.size}):")
        if vals.shape[1] == 0:
            raise ParameterError("joint_torques needs at least one column",
                                 field="joint_torques.values", value=f"shape {vals.shape}",
                                 valid="(n_times, nv)")
        return cls(vals.copy(), t.copy())

    @property
    def nv(self) -> int:
        """Number of degrees of freedom the schedule is for."""
        return int(self.values.shape[-1])

    def __call__(self, t_s: float | np.ndarray) -> np.ndarray:
        """The torques at time(s) ``t_s`` [s]: shape (nv,) or (len(t), nv)."""
        return piecewise_linear(self.t_s, self.values, t_s)

    def describe(self) -> dict:
        """JSON-ready description."""
        if self.t_s is None:
            return {"kind": "constant", "values": self.values.tolist()}
        return {"kind": "sampled", "n_samples": int(self.t_s.size), "nv": self.nv}


def activation_on_grid(schedule: Any, n_muscles: int, t: np.ndarray) -> np.ndarray:
    """The activation of every muscle at the times ``t``: shape (len(t), n_muscles).

    ``schedule`` must be an :class:`ActivationSchedule` for ``n_muscles`` muscles, or None
    for a run without muscles. ParameterError otherwise (a plain list, a schedule for
    another muscle set).
    """
    if schedule is None:
        if n_muscles:
            raise ParameterError(
                "a run with muscles needs an activation schedule", field="schedule",
                value=None, valid=f"an ActivationSchedule for {n_muscles} muscles, e.g. "
                "ActivationSchedule.constant(levels, muscles.hill)")
        return np.zeros((t.size, 0))
    if not isinstance(schedule, ActivationSchedule):
        raise ParameterError(
            "the schedule must be an ActivationSchedule", field="schedule",
            value=f"{type(schedule).__name__} {_short(schedule)}",
            valid="ActivationSchedule.constant(levels, muscles.hill), .step_response(...) "
            "or .sampled(t_s, values, muscles.hill)")
    if schedule.n_muscles != n_muscles:
        raise ParameterError("the activation schedule has the wrong number of muscles",
                             field="schedule", value=schedule.n_muscles,
                             valid=f"{n_muscles} (the muscle set)")
    return np.asarray(schedule(t), dtype=float).reshape(t.size, n_muscles)


def torques_on_grid(joint_torques: Any, nv: int, t: np.ndarray) -> np.ndarray:
    """The generalised joint forces at the times ``t``: shape (len(t), nv) (zeros if None)."""
    if joint_torques is None:
        return np.zeros((t.size, nv))
    if not isinstance(joint_torques, JointTorqueSchedule):
        raise ParameterError(
            "joint_torques must be a JointTorqueSchedule", field="joint_torques",
            value=f"{type(joint_torques).__name__} {_short(joint_torques)}",
            valid="JointTorqueSchedule.constant(values_nv) or .sampled(t_s, values)")
    if joint_torques.nv != nv:
        raise ParameterError("joint_torques has the wrong number of degrees of freedom",
                             field="joint_torques", value=joint_torques.nv,
                             valid=f"nv = {nv} (the model)")
    return np.asarray(joint_torques(t), dtype=float).reshape(t.size, nv)


def _short(value: Any) -> str:
    s = repr(value)
    return s if len(s) <= 60 else s[:57] + "..."
