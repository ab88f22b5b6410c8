"""External wrenches on frames, as schedules for both integrator families.

An :class:`ExternalWrenchSchedule` is a force ``f(t)`` [N] applied at the origin of a
frame and a moment ``m(t)`` [N m], both in world components. Its generalised force is
``tau = J(q)^T [f; m]`` with ``J`` the frame Jacobian in the ``LOCAL_WORLD_ALIGNED``
convention (origin velocity and angular velocity in world components): the virtual work
``f . dp + m . dtheta``. It depends on the configuration, so in the variational integrator
it is evaluated at the nodes like the muscles' generalised force and enters the DEL as
the trapezoidal discrete forces ``f-_n = f+_n = h/2 tau(q_n, t_n)`` (the same convention as
:class:`~musclefinger.dynamics.schedules.JointTorqueSchedule`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ..checks import finite_array, piecewise_linear, tuple_of
from ..errors import ParameterError, UnknownNameError

__all__ = ["ExternalWrenchSchedule", "wrench_generalized_force", "wrench_generalized_force_sx",
           "check_wrenches"]


@dataclass(frozen=True, eq=False)
class ExternalWrenchSchedule:
    """A wrench ``[fx, fy, fz, mx, my, mz]`` [N, N m] (world components) on a frame.

    The force acts at the frame's origin. Build with :meth:`constant` or :meth:`sampled`
    (piecewise linear in time, held outside the samples).
    """

    frame: str
    values: np.ndarray
    t_s: np.ndarray | None = None

    @classmethod
    def constant(cls, frame: str, force_n: Any = (0.0, 0.0, 0.0),
                 moment_nm: Any = (0.0, 0.0, 0.0)) -> ExternalWrenchSchedule:
        """The same force [N] and moment [N m] at every time."""
        f = finite_array(force_n, "wrench.force_n", (3,), unit="N")
        m = finite_array(moment_nm, "wrench.moment_nm", (3,), unit="N m")
        return cls(_frame_name(frame), np.concatenate([f, m]), None)

    @classmethod
    def sampled(cls, frame: str, t_s: Any, force_n: Any, moment_nm: Any | None = None
                ) -> ExternalWrenchSchedule:
        """Piecewise linear through the forces (n, 3) [N] and moments (n, 3) [N m]."""
        t = finite_array(t_s, "wrench.t_s", (None,), unit="s")
        if t.size < 1 or np.any(np.diff(t) <= 0):
            raise ParameterError("the sample times of a wrench must strictly increase",
                                 field="wrench.t_s", value=f"{t.size} times",
                                 valid="at least one time, strictly increasing [s]")
        f = finite_array(force_n, "wrench.force_n", (t.size, 3), unit="N")
        m = (np.zeros((t.size, 3)) if moment_nm is None
             else finite_array(moment_nm, "wrench.moment_nm", (t.size, 3), unit="N m"))
        return cls(_frame_name(frame), np.hstack([f, m]), t.copy())

    def __call__(self, t_s: float | np.ndarray) -> np.ndarray:
        """The wrench at time(s) ``t_s`` [s]: shape (6,) or (len(t), 6)."""
        return piecewise_linear(self.t_s, self.values, t_s)


def _frame_name(frame: Any) -> str:
    if not isinstance(frame, str) or not frame:
        raise ParameterError("a wrench needs the name of the frame it acts on",
                             field="wrench.frame", value=frame, valid="a frame name")
    return frame


def check_wrenches(model, wrenches: Any) -> tuple[ExternalWrenchSchedule, ...]:
    """The wrenches as a tuple, each on a frame of ``model`` (typed errors otherwise)."""
    if wrenches is None:
        return ()
    out = tuple_of(wrenches, ExternalWrenchSchedule, "wrenches",
                   "an ExternalWrenchSchedule or a sequence of them")
    frames = [f.name for f in model.pin.frames]
    for w in out:
        if not model.pin.existFrame(w.frame):
            raise UnknownNameError("frame", w.frame, frames, field="wrenches")
    return out


def wrench_generalized_force(model, q: np.ndarray, frame: str, wrench: np.ndarray
                             ) -> np.ndarray:
    """``J(q)^T [f; m]`` (nv) [N m or N] with Pinocchio's frame Jacobian (world-aligned)."""
    mdl = model.pin
    data = mdl.createData()
    fid = mdl.getFrameId(frame)
    jac = pin.computeFrameJacobian(mdl, data, np.asarray(q, dtype=float), fid,
                                   pin.LOCAL_WORLD_ALIGNED)
    return jac.T @ np.asarray(wrench, dtype=float)


def wrench_generalized_force_sx(sym, q, frame: str, wrench):
    """The same as an SX expression of ``q`` and the wrench: the velocity gradient of the
    power ``f . v_origin + m . omega`` (linear in the velocity)."""
    v = ca.SX.sym("v_w", sym.nv)
    lin, ang = sym.frame_velocity_sx(q, v, frame, "local_world_aligned")
    power = ca.dot(wrench[:3], lin) + ca.dot(wrench[3:], ang)
    return ca.substitute(ca.gradient(power, v), v, ca.DM.zeros(sym.nv))
