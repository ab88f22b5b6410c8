"""The variational integrator: symplectic momentum method with muscles (eq. 5-12, 13-22).

One job: running the forward variational stepper (the start state, the chunked runs, the
acceptance of every step and its fallbacks, the failure and the trajectory); the step it
runs, its CasADi functions, is built in :mod:`.variational_step` and the discrete
mechanics it solves live in :mod:`.discrete`.

One step n -> n+1 solves the forced discrete Euler-Lagrange equation (eq. 8) for the
increment u (the nodal reparametrisation, eq. 11-12), and the muscle equations at node
n+1: force balance (13) and the trapezoidal rule (22) for every muscle (the equations and
the structure the step exploits: :mod:`.variational_step`). The start is
``p(0) = M(q0) v0`` (at rest by default) with the CC states in isometric equilibrium at
the starting posture and activation (:meth:`MuscleSet.isometric_states`).

Acceptance
----------
The iterations are not trusted: every step returns the largest scaled residual of all its
equations at the returned point (DEL scaled by the run's momentum scale
:func:`~musclefinger.dynamics.scales.momentum_scale`, the larger of ``h`` times the force
scale of gravity, muscles and applied forces and the initial momentum; force balance by
F_im, trapezoid by |v_max|). A step above ``tol`` is redone by a deeper iteration (exact Newton
Jacobian, more iterations; an MX function calling the fast step's pieces, so cheap to
build), then by CasADi's iterating Newton rootfinder on the coupled
system; if that fails too, :class:`~musclefinger.errors.ConvergenceError` names the step,
time and residual and carries the trajectory up to the step before (``exc.trajectory``).

Chunks
------
The steps run in chunks, one CasADi call per chunk (``mapaccum`` of the step function,
compiled or in the virtual machine: :mod:`.variational_step`, "Speed"). The chunk calls
read and write the trajectory arrays in place (CasADi function buffers); after a fallback
the chunks shrink (the rest of a chunk after an unsettled step is recomputed) and grow
back.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from ..checks import (
    check_mass_matrix,
    check_unit_quaternions,
    finite_array,
    positive_int,
    positive_number,
    time_grid,
)
from ..errors import ConvergenceError, ParameterError
from ..muscles.cc_state import regularization_active
from ..muscles.path import MuscleSet
from .discrete import DiscreteMechanics
from .scales import generalized_force_scale, momentum_scale
from .schedules import JointTorqueSchedule, activation_on_grid, torques_on_grid
from .trajectory import ActivationSchedule, Trajectory
from .variational_step import VariationalStep
from .wrenches import check_wrenches, wrench_generalized_force

__all__ = ["VariationalIntegrator", "simulate_variational"]

#: Smallest chunk after fallbacks (chunks shrink by 8 after a fallback, grow by 2 after a
#: clean one, so a run with frequent fallbacks does not redo long chunk tails). One: on
#: myoFinger at 1 ms, where one step in ten falls back, 16 cost 20 % more per step
#: (409 against 339 us in the virtual machine); the steps are the same either way.
_MIN_CHUNK = 1


class VariationalIntegrator(VariationalStep):
    """A built-once stepper for one model, muscle set and time step.

    The step functions are those of
    :class:`~musclefinger.dynamics.variational_step.VariationalStep` (its attributes, e.g.
    :attr:`step` and :attr:`definition_key`); this class runs them.

    Parameters
    ----------
    model, muscles, dt_s, gravity, smooth, compile, compile_threshold, sym, mechanics:
        As for :class:`~musclefinger.dynamics.variational_step.VariationalStep`, which
        builds the step from them; so are ``max_iter``, ``del_iterations``,
        ``muscle_iterations``, ``wrench_frames``, ``muscle_rule``, ``elastic`` and
        ``contacts``.
    tol:
        Acceptance threshold on the largest scaled residual of a step: the DEL residual
        (eq. 8) is divided by the run's momentum scale
        (:func:`~musclefinger.dynamics.scales.momentum_scale`: ``h`` times the force scale
        of gravity, muscles and applied joint torques, or the initial momentum if larger),
        the muscle equations by F_im and |v_max|.
    chunk:
        Steps per CasADi call.
    """

    def __init__(self, model, muscles: MuscleSet | None, dt_s: float, *,
                 gravity=None, smooth: bool = False,
                 tol: float = 1e-9, max_iter: int = 50, del_iterations: int = 3,
                 muscle_iterations: int = 5, compile: bool | str = "auto",
                 chunk: int = 2000, compile_threshold: int = 50000, sym=None,
                 mechanics: DiscreteMechanics | None = None,
                 wrench_frames: Sequence[str] = (),
                 muscle_rule: str = "trapezoid", elastic: str = "forcing",
                 contacts=None) -> None:
        positive_number(tol, "tol")
        self.tol = float(tol)
        self.chunk = positive_int(chunk, "chunk")
        super().__init__(model, muscles, dt_s, gravity=gravity, smooth=smooth,
                         max_iter=max_iter, del_iterations=del_iterations,
                         muscle_iterations=muscle_iterations, compile=compile,
                         compile_threshold=compile_threshold, sym=sym, mechanics=mechanics,
                         wrench_frames=wrench_frames, muscle_rule=muscle_rule,
                         elastic=elastic, contacts=contacts)
        # scales: generalised force scale (gravity at neutral plus the muscles' reach); the
        # momentum scale of a run adds its joint torques and initial momentum (run())
        self.tau_scale_nm = generalized_force_scale(self.model, self.muscles)
        self.p_scale = momentum_scale(self.h, self.tau_scale_nm)
        self._isometric: dict[tuple[bytes, bytes], np.ndarray] = {}
        #: steps of the last run that needed the fallbacks (and of those, the rootfinder)
        self.fallback_steps = 0
        self.rootfinder_steps = 0

    # ----------------------------------------------------------------------------------
    def initial_state(self, q0: np.ndarray, act0: np.ndarray, v0: np.ndarray | None = None,
                      dl_cc0_m: np.ndarray | None = None, tau0_nm: np.ndarray | None = None,
                      p_scale: float | None = None,
                      wrench0: np.ndarray | None = None) -> np.ndarray:
        """Carried state X at t = 0.

        ``p(0) = M(q0) v0`` (v0 = 0 by default: at rest), the CC states isometric at q0
        and act0 unless given, ``tau0_nm`` the joint torques at t = 0 (default 0),
        ``p_scale`` the momentum scale of the DEL residual (default the integrator's),
        ``wrench0`` (n_frames, 6) the wrenches on :attr:`wrench_frames` at t = 0.
        """
        q0 = finite_array(q0, "q0", (self.nq,), what=f"nq = {self.nq}")
        q0 = check_unit_quaternions(self.model.pin, q0, "q0")
        v0 = (np.zeros(self.nv) if v0 is None
              else finite_array(v0, "v0", (self.nv,), unit="rad/s or m/s",
                                what=f"nv = {self.nv}"))
        m = pin.crba(self.model.pin, self.model.pin.createData(), q0)
        m = np.triu(m) + np.triu(m, 1).T
        check_mass_matrix(self.model.pin, q0, m)
        if dl_cc0_m is None:
            # the isometric equilibrium (a Brent solve per muscle) is remembered per start
            key = (q0.tobytes(), np.asarray(act0, dtype=float).tobytes())
            dl = self._isometric.get(key)
            if dl is None:
                dl = (self.muscles.isometric_states(q0, act0, self.smooth) if self.nm
                      else np.zeros(0))
                if len(self._isometric) > 32:
                    self._isometric.clear()
                self._isometric[key] = dl
            dl = dl.copy()
        else:
            dl = finite_array(dl_cc0_m, "dl_cc0_m", (self.nm,), unit="m",
                              what=f"one CC elongation per muscle ({self.nm})")
        tau0 = np.zeros(self.nv) if tau0_nm is None else np.asarray(tau0_nm, float).reshape(-1)
        if wrench0 is not None:
            for frame, w in zip(self.wrench_frames, np.asarray(wrench0, float), strict=True):
                tau0 = tau0 + wrench_generalized_force(self.model, q0, frame, w)
        # the nodal generalised force: the muscles' in the forcing form, none in the potential
        q_f = (np.zeros(self.nv) if self.potential
               else np.asarray(self.dm.generalized_force(q0, dl)).reshape(-1)) + tau0
        xs = self.layout.x_slices()
        X = np.zeros(self.layout.nx)
        X[xs["q"]], X[xs["p"]], X[xs["dl"]] = q0, m @ v0, dl
        X[xs["a"]] = np.asarray(act0, dtype=float).reshape(-1)[:self.nm]
        X[xs["u"]] = X[xs["u_prev"]] = self.h * v0
        X[xs["Q"]] = q_f
        X[xs["s"]] = self.p_scale if p_scale is None else p_scale
        return X

    def _redo(self, X: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One step with the fallbacks: the deeper unrolled Newton, then the rootfinder."""
        best = None
        self.fallback_steps += 1
        for k, fn in enumerate((self.step_deep, self.step_robust)):
            xn, y = fn(X, act)
            xn, y = np.asarray(xn).reshape(-1), np.asarray(y).reshape(-1)
            y[0] = self._residuals(y[:, None])[0]
            self.rootfinder_steps += k
            if best is None or y[0] < best[1][0]:
                best = (xn, y)
            if y[0] <= self.tol:
                return xn, y
        return best

    def run(self, schedule: ActivationSchedule | None = None, t_end_s: float | None = None, *,
            q0=None, v0=None, dl_cc0_m=None, joint_torques: JointTorqueSchedule | None = None,
            wrenches=None, progress: Callable[[float, float], None] | None = None
            ) -> Trajectory:
        """Integrate from t = 0 to t_end (N = t_end/h steps) and return the trajectory.

        Parameters
        ----------
        schedule:
            The muscles' :class:`ActivationSchedule`; None for a run without muscles.
        t_end_s:
            End time [s], a whole number of steps (:func:`musclefinger.checks.time_grid`).
        q0, v0:
            Initial configuration (nq; default the neutral one; quaternions of unit norm)
            and tangent velocity (nv; default 0) [rad/s, m/s]: ``p(0) = M(q0) v0``.
        dl_cc0_m:
            Initial CC elongations [m]; default isometric at q0 and the activation at 0.
        joint_torques:
            A :class:`~musclefinger.dynamics.schedules.JointTorqueSchedule` of generalised
            forces (nv) [N m or N], applied as the trapezoidal discrete forces
            ``f-_n = f+_n = h/2 tau(t_n)`` beside the muscles' ``h/2 Q_n``.
        wrenches:
            :class:`~musclefinger.dynamics.wrenches.ExternalWrenchSchedule` (one or a
            sequence) on frames declared in ``wrench_frames``; the same trapezoidal
            convention with ``tau = J(q_n)^T w(t_n)``.
        progress:
            Optional ``progress(t_done_s, t_end_s)``.

        Raises
        ------
        ParameterError
            Bad input (before any step).
        ConvergenceError
            A step did not converge; ``exc.trajectory`` holds the nodes before it.
        """
        if t_end_s is None:
            raise ParameterError("run() needs the end time", field="t_end_s", value=None,
                                 valid="a whole number of steps [s]")
        n_steps = time_grid(self.h, t_end_s)
        if progress is not None and not callable(progress):
            raise ParameterError("progress must be callable or None", field="progress",
                                 value=type(progress).__name__, valid="callable(t_done, t_end)")
        t = self.h * np.arange(n_steps + 1)
        acts = activation_on_grid(schedule, self.nm, t)
        taus = torques_on_grid(joint_torques, self.nv, t)
        wr = self._wrenches_on_grid(wrenches, t)
        q0 = self.model.neutral() if q0 is None else q0
        X0 = self.initial_state(q0, acts[0], v0, dl_cc0_m, taus[0],
                                wrench0=wr[0].reshape(-1, 6) if wr.size else None)
        xs0 = self.layout.x_slices()
        X0[xs0["s"]] = momentum_scale(self.h, self.tau_scale_nm + self._wrench_scale(wr),
                                      taus, X0[xs0["p"]])

        wall = time.perf_counter()
        compiled = self.uses_compiled(n_steps)
        compile_time = self.compile_time_s
        if compiled:
            self._step_fn(True)
            compile_time = self.compile_time_s - compile_time
            compiled = self._compiled_step is not None
        wall_run = time.perf_counter()
        self.fallback_steps = self.rootfinder_steps = 0
        lay = self.layout
        out = self._outputs(n_steps + 1, X0)
        # per-chunk buffers, node-major (C order): a block of rows is the column-major
        # matrix CasADi writes, so the chunk call fills them in place; the fields the
        # trajectory keeps are copied out, so memory grows with the stored trajectory only
        size = min(self.chunk, n_steps)
        xbuf, ybuf = np.empty((size, lay.nx)), np.empty((size, lay.ny))
        ins = np.ascontiguousarray(np.hstack([acts, taus, wr]))
        X = X0.copy()
        done = 0
        next_report = 0
        span = self.chunk  # shrinks after a fallback (the rest of that chunk is redone)
        while done < n_steps:
            k = min(span, n_steps - done)
            buf, trigger = self._chunk_fn(k, compiled).buffer()
            buf.set_arg(0, memoryview(X))
            buf.set_arg(1, memoryview(ins[done + 1:done + 1 + k]))
            buf.set_res(0, memoryview(xbuf[:k]))
            buf.set_res(1, memoryview(ybuf[:k]))
            trigger()
            bad = np.flatnonzero(~(self._residuals(ybuf[:k].T) <= self.tol))
            good = int(bad[0]) if bad.size else k
            if good:
                self._store(out, done + 1, xbuf[:good], ybuf[:good])
                X = xbuf[good - 1].copy()
            done += good
            span = max(_MIN_CHUNK, span // 8) if bad.size else min(self.chunk, 2 * span)
            if bad.size:  # redo the first unsettled step with the fallbacks, then go on
                xn, y = self._redo(X, ins[done + 1])
                if not y[0] <= self.tol:
                    raise self._failure(out, t, acts, done, float(y[0]),
                                        time.perf_counter() - wall)
                self._store(out, done + 1, xn[None, :], y[None, :])
                X = xn.copy()
                done += 1
            if progress is not None and (done >= next_report or done == n_steps):
                progress(done * self.h, n_steps * self.h)
                next_report = done + max(1, n_steps // 100)
        run_wall = time.perf_counter() - wall_run
        traj = self._trajectory(out, t, acts, time.perf_counter() - wall)
        traj.add_contact_report(self.contacts, self.sym)
        traj.info.update({"compiled": bool(compiled), "compile_time_s": compile_time,
                          "step_wall_time_s": run_wall,
                          "p_scale_nms": float(X0[lay.x_slices()["s"]][0])})
        if joint_torques is not None:
            traj.info["joint_torques"] = joint_torques.describe()
        return traj

    def _wrenches_on_grid(self, wrenches, t: np.ndarray) -> np.ndarray:
        """The wrenches on :attr:`wrench_frames` at the times ``t``: (len(t), 6 n_frames)."""
        out = np.zeros((t.size, 6 * len(self.wrench_frames)))
        for w in check_wrenches(self.model, wrenches):
            if w.frame not in self.wrench_frames:
                raise ParameterError(
                    "a wrench acts on a frame the integrator was not built for",
                    field="wrenches", value=w.frame,
                    valid=f"one of wrench_frames = {self.wrench_frames!r} (declare it: "
                    "VariationalIntegrator(..., wrench_frames=(...)))")
            k = self.wrench_frames.index(w.frame)
            out[:, 6 * k:6 * (k + 1)] += w(t)
        return out

    def _wrench_scale(self, wr: np.ndarray) -> float:
        """Largest generalised force of the wrenches at the neutral pose, over the run [N m]."""
        if not wr.size:
            return 0.0
        q = self.model.neutral()
        jac = [pin.computeFrameJacobian(self.model.pin, self.model.pin.createData(), q,
                                        self.model.frame_id(f), pin.LOCAL_WORLD_ALIGNED)
               for f in self.wrench_frames]
        peak = np.abs(wr).max(axis=0).reshape(-1, 6)
        return float(sum(np.abs(j.T) @ w for j, w in zip(jac, peak, strict=True)).max())

    @staticmethod
    def _residuals(ys: np.ndarray) -> np.ndarray:
        """Per-step largest scaled residual, inf where any residual is NaN or infinite."""
        return np.where(np.isfinite(ys[1]), ys[0], np.inf)

    def _failure(self, out, t, acts, step, residual, wall) -> ConvergenceError:
        part = {k: v[:step + 1].copy() for k, v in out.items()}
        traj = self._trajectory(part, t[:step + 1], acts[:step + 1].copy(), wall)
        traj.add_contact_report(self.contacts, self.sym)
        traj.converged = False
        traj.message = (f"Newton did not converge at step {step + 1} "
                        f"(t = {t[step + 1]:.6g} s), scaled residual {residual:.3e}")
        return ConvergenceError("the variational step did not converge", step=step + 1,
                                time=float(t[step + 1]), residual=residual, trajectory=traj,
                                valid=f"scaled residual <= {self.tol:g}")

    # ----------------------------------------------------------------------------------
    #: the state fields and per-step outputs a trajectory keeps
    _X_KEEP = ("q", "p", "dl", "v")
    _Y_KEEP = ("res", "vel", "kin", "pot", "tip", "L", "l_mtc", "f_mtc", "dW", "dI")

    def _outputs(self, n: int, X0: np.ndarray) -> dict[str, np.ndarray]:
        """Allocate the trajectory's arrays (n nodes) and fill node 0 from the start state."""
        lay = self.layout
        xs, ys = lay.x_slices(), lay.y_slices()
        out = {f"x_{k}": np.empty((n, xs[k].stop - xs[k].start)) for k in self._X_KEEP}
        out.update({f"y_{k}": np.empty((n, ys[k].stop - ys[k].start)) for k in self._Y_KEEP})
        for k in self._X_KEEP:
            out[f"x_{k}"][0] = X0[xs[k]]
        # node 0 is not the output of a step: its row from the node function
        y0 = np.zeros(lay.ny)
        node0 = np.asarray(self._node(X0[xs["q"]], X0[xs["p"]], X0[xs["dl"]])[0]).reshape(-1)
        y0[2:2 + node0.size] = node0
        for k in self._Y_KEEP:
            out[f"y_{k}"][0] = y0[ys[k]]
        return out

    def _store(self, out: dict[str, np.ndarray], row: int, xb: np.ndarray,
               yb: np.ndarray) -> None:
        lay = self.layout
        xs, ys = lay.x_slices(), lay.y_slices()
        rows = slice(row, row + xb.shape[0])
        for k in self._X_KEEP:
            out[f"x_{k}"][rows] = xb[:, xs[k]]
        for k in self._Y_KEEP:
            out[f"y_{k}"][rows] = yb[:, ys[k]]

    def _trajectory(self, out: dict[str, np.ndarray], t: np.ndarray, acts: np.ndarray,
                    wall: float) -> Trajectory:
        lay = self.layout
        n = t.size
        q, dl, vcc = out["x_q"], out["x_dl"], out["x_v"]
        ang = imp = point = None
        if lay.mom:
            ang = out["y_L"]
            imp = np.cumsum(out["y_dI"], axis=0, out=out["y_dI"])
            point = np.asarray(self.dm.balance_point(q[0])).reshape(-1)
        res = out["y_res"][:, 0]
        nm = self.nm
        reg = 0
        if nm and n > 1:
            reg = int(sum(np.count_nonzero(regularization_active(dl[1:, k], vcc[1:, k], m.hill))
                          for k, m in enumerate(self.muscles.muscles)))
        return Trajectory(
            model=self.model.name, integrator="variational", t_s=t, q=q, v=out["y_vel"],
            activation=np.asarray(acts).reshape(n, nm), dl_cc_m=dl, v_cc_m_s=vcc,
            l_mtc_m=out["y_l_mtc"], f_mtc_n=out["y_f_mtc"], kinetic_j=out["y_kin"][:, 0],
            potential_j=out["y_pot"][:, 0],
            work_j=np.cumsum(out["y_dW"][:, 0], out=out["y_dW"][:, 0]),
            muscle_names=self.muscles.names, fingertip_m=out["y_tip"] if lay.tip else None,
            p=out["x_p"], angular_momentum=ang, angular_impulse=imp, balance_point_m=point,
            residual=res, converged=True, dt_s=self.h, wall_time_s=wall,
            info={"tau_scale_nm": self.tau_scale_nm, "tol": self.tol, "smooth": self.smooth,
                  "del_iterations": self.del_iterations,
                  "muscle_iterations": self.muscle_iterations,
                  "elastic": self.elastic,
                  "muscle_model": self.muscles.muscle_model if self.muscles else None,
                  "fallback_steps": self.fallback_steps,
                  "rootfinder_steps": self.rootfinder_steps,
                  "regularized_nodes": reg,
                  "residual_max": float(res[1:].max()) if n > 1 else 0.0},
        )


def simulate_variational(model, muscles: MuscleSet | None = None,
                         schedule: ActivationSchedule | None = None, *,
                         t_end_s: float, dt_s: float = 1e-4, q0=None, v0=None, dl_cc0_m=None,
                         gravity=None, joint_torques: JointTorqueSchedule | None = None,
                         wrenches=None, smooth: bool = False, compile: bool | str = "auto",
                         progress=None, tol: float = 1e-9, contacts=None) -> Trajectory:
    """Simulate with the variational integrator (see :class:`VariationalIntegrator`;
    ``contacts`` a :class:`~musclefinger.contact.ContactSet` of the model)."""
    frames = tuple(dict.fromkeys(w.frame for w in check_wrenches(model, wrenches)))
    vi = VariationalIntegrator(model, muscles, dt_s, gravity=gravity, smooth=smooth,
                               compile=compile, tol=tol, wrench_frames=frames,
                               contacts=contacts)
    return vi.run(schedule, t_end_s, q0=q0, v0=v0, dl_cc0_m=dl_cc0_m,
                  joint_torques=joint_torques, wrenches=wrenches, progress=progress)
