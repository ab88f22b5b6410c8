"""Initial guesses of a DMOCC problem on its nodes (paper section 5).

:func:`initial_guess` makes the guess a problem's :class:`~.problem.Guess` asks for: a
forward simulation at constant controls (:func:`forward_run`; with ``guess.fit`` its
activations searched by :func:`fitted_guess`), the geodesic to a final configuration
(:func:`interpolated_guess`), or a previous ``solution.npz`` resampled onto the nodes
(:func:`previous_guess`). Each returns the guess trajectory and its torques (N + 1, nu)
[N m or N]; :func:`start_point` turns them into the NLP's point and parameters.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..dynamics import JointTorqueSchedule, tendon_frequency
from ..dynamics.trajectory import ActivationSchedule, Trajectory
from ..errors import ConvergenceError, OCPError
from ..fileio import load_npz
from ..muscles.cc_state import isometric_cc_state
from .assembly import NLPFunctions, parameters
from .excitation import start_excitation
from .problem import FIT_LEVELS, FIT_SWEEPS, FinalConfiguration
from .transcription import Transcription

__all__ = ["initial_guess", "guess_levels", "forward_run", "fitted_guess",
           "interpolated_guess", "previous_guess", "guess_trajectory", "start_point",
           "term_violation"]

#: A guess: its trajectory on the nodes and its torques (N + 1, nu) [N m or N].
GuessPair = tuple[Trajectory, np.ndarray]


def initial_guess(model, tr: Transcription, nlp: NLPFunctions) -> tuple[GuessPair, dict | None]:
    """The guess of ``tr.problem`` on the nodes, and the fitted guess's record (its
    activations, term violation, forward runs, time [s] and trajectory; None unless
    ``guess.fit``)."""
    problem = tr.problem
    g = problem.guess
    kind = problem.guess_kind
    if g.fit and kind != "forward":
        raise OCPError("only a forward guess is fitted, and guess.kind 'auto' is "
                       "'interpolate' for a problem with a final configuration",
                       file=problem.source, field="guess.fit", value=True,
                       valid="false, or guess.kind 'forward'")
    if kind == "forward":  # constant controls (their activations fitted with guess.fit)
        levels, tau = guess_levels(tr)
        if g.fit:
            return fitted_guess(model, tr, nlp, levels, tau)
        return forward_run(model, tr, levels, tau), None
    if kind == "interpolate":
        return interpolated_guess(model, tr), None
    return previous_guess(model, tr, Path(kind)), None


def guess_levels(tr: Transcription) -> tuple[np.ndarray, np.ndarray]:
    """The guess's constant activations (clipped to [A0, 1]) and torques (clipped to the
    actuators' bounds)."""
    g = tr.problem.guess
    if tr.nm:
        act = g.activation
        if act is None:
            levels = tr.a0.copy()
        elif isinstance(act, dict):
            levels = tr.a0.copy()
            for k, v in act.items():
                levels[tr.muscles.names.index(k)] = v
        else:
            levels = np.asarray(act, dtype=float)
        levels = np.clip(levels, tr.a0, 1.0)
    else:
        levels = np.zeros(0)
    tau = np.zeros(tr.nu)
    if g.torque is not None:
        if len(g.torque) != tr.nu:
            raise OCPError(f"the problem has {tr.nu} actuated degrees of freedom",
                           file=tr.problem.source, field="guess.torque",
                           value=list(g.torque), valid=f"{tr.nu} numbers")
        tau = np.clip(np.asarray(g.torque), tr.tau_lower, tr.tau_upper)
    return levels, tau


def start_point(tr: Transcription, guess: Trajectory, tau: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(x0, NLP parameters) of a guess.

    With activation dynamics the guess's activation is taken as the excitation and the
    activation is integrated from it (:func:`~.excitation.start_excitation`), so the guess
    satisfies the activation dynamics' rows exactly."""
    act, exc = guess.activation, None
    if tr.ne:
        exc, act = start_excitation(tr, guess.activation)
    x0, ref = tr.start_point(guess.q, guess.dl_cc_m, guess.v_cc_m_s, act, tau, exc)
    return x0, parameters(tr, ref)


def term_violation(tr: Transcription, nlp: NLPFunctions, guess: GuessPair
                   ) -> tuple[float, float]:
    """(summed violation of the term rows, the target rows' distance from their boxes'
    centres) at a guess, in the rows' scaled units. Rows at every node (joint and
    path bounds) are summed over the nodes, so their weight grows with N against the
    final node's target; the search prefers zero violation of both, which the
    grasp's fitted guesses reach at every N of the benchmark."""
    x0, par = start_point(tr, *guess)
    g = np.asarray(nlp.g(x0, par)).ravel()
    viol = off = 0.0
    for b in tr.blocks:
        if not b.term:
            continue
        v = g[b.row0:b.row0 + b.m * b.count]
        lo, hi = np.tile(b.lower, b.count), np.tile(b.upper, b.count)
        viol += float(np.sum(np.maximum(lo - v, 0.0) + np.maximum(v - hi, 0.0)))
        if b.name.startswith("target_"):
            off += float(np.sum(np.abs(v - 0.5 * (lo + hi))))
    return viol, off


def fitted_guess(model, tr: Transcription, nlp: NLPFunctions, levels: np.ndarray,
                 tau: np.ndarray) -> tuple[GuessPair, dict]:
    """:attr:`~.problem.Guess.fit`: a coordinate search over each muscle's constant
    activation on :data:`~.problem.FIT_LEVELS`, from ``levels``, for the forward run
    that violates the problem's terms least (ties: nearest the targets' centres).

    Returns the guess and its record: the activations, term violation, number of forward
    runs, time [s] and the guess trajectory."""
    problem = tr.problem
    if not tr.nm:
        raise OCPError("a fitted guess chooses the muscles' activations, and the "
                       "problem has no muscles", file=problem.source,
                       field="guess.fit", value=True, valid="false")
    t0 = time.perf_counter()
    muscles = tr.muscles
    runs: dict[tuple[float, ...], tuple[tuple[float, float], Any]] = {}
    # the start's isometric CC states (a Brent solve each), per muscle and level: one
    # muscle's depends on its own activation alone, and the search moves one at a time
    lengths = muscles.lengths(tr.q_start)
    iso: dict[tuple[int, float], float] = {}

    def start_states(key: tuple[float, ...]) -> np.ndarray:
        for j, a in enumerate(key):
            if (j, a) not in iso:
                iso[(j, a)] = isometric_cc_state(float(lengths[j]), a,
                                                 muscles.muscles[j].hill,
                                                 problem.muscle.smooth)
        return np.array([iso[(j, a)] for j, a in enumerate(key)])

    def score(lv: np.ndarray) -> tuple[float, float]:
        key = tuple(float(a) for a in lv)
        if key not in runs:
            try:
                guess = forward_run(model, tr, np.array(key), tau, start_states(key))
            except OCPError:  # this level's forward run failed: not a candidate
                runs[key] = ((math.inf, math.inf), None)
            else:
                viol, off = term_violation(tr, nlp, guess)
                if not (math.isfinite(viol) and math.isfinite(off)):
                    runs[key] = ((math.inf, math.inf), None)  # a run gone non-finite
                else:  # round-off in the violation must not decide between two levels
                    runs[key] = ((round(viol, 9), off), guess)
        return runs[key][0]

    best_lv = np.array(levels, dtype=float)
    best = score(best_lv)
    for _ in range(FIT_SWEEPS):
        moved = False
        for j in range(tr.nm):
            for a in FIT_LEVELS:
                trial = best_lv.copy()
                trial[j] = max(a, tr.a0[j])
                sc = score(trial)
                if sc < best:
                    best, best_lv, moved = sc, trial, True
        if not moved:
            break
    guess = runs[tuple(float(a) for a in best_lv)][1]
    if guess is None:
        raise OCPError("no forward simulation for the fitted guess succeeded",
                       file=problem.source, field="guess.fit", value=True,
                       valid="false, or another guess.kind")
    record = {"activation": [float(a) for a in best_lv], "term_violation": best[0],
              "forward_runs": len(runs), "time_s": time.perf_counter() - t0,
              "trajectory": guess[0]}
    return guess, record


def forward_run(model, tr: Transcription, levels: np.ndarray, tau: np.ndarray,
                dl_cc0_m: np.ndarray | None = None) -> GuessPair:
    """A forward simulation at constant activations ``levels`` and torques ``tau``
    (from the CC states ``dl_cc0_m`` [m]; None: isometric at the start)."""
    problem = tr.problem
    muscles = tr.muscles
    sched = ActivationSchedule.constant(levels, muscles.hill) if tr.nm else None
    kw: dict[str, Any] = {"q0": tr.q_start, "dl_cc0_m": dl_cc0_m}
    if problem.start.velocity is not None:
        kw["v0"] = np.asarray(problem.start.velocity)
    if tr.nu and np.any(tau != 0):
        full = np.zeros(tr.nv)
        full[tr.actuated_dofs] = tau
        kw["joint_torques"] = JointTorqueSchedule.constant(full)
    last: Exception | None = None
    T = problem.horizon.duration_s
    # the run's step h / k is within the undamped stability limit of the tendon
    # oscillation, h omega < 2 (dynamics.scales.tendon_frequency): the DEL at the
    # problem's own step is the optimiser's to satisfy, but a forward run beyond
    # the limit at constant activation may blow up and make a useless guess
    omega = tendon_frequency(model, muscles, tr.q_start) if tr.nm else 0.0
    k0 = max(1, math.ceil(tr.h * omega / 2.0 - 1e-9))
    for k in (k0, 2 * k0, 5 * k0, 10 * k0, 20 * k0):
        vi = tr.integrator(k)
        try:
            traj = vi.run(sched, T, **kw)
            return traj.subsample(k), np.tile(tau, (tr.N + 1, 1))
        except ConvergenceError as exc:
            last = exc
    raise OCPError(f"the forward simulation for the initial guess failed: {last}",
                   field="guess.kind", value="forward",
                   valid="'interpolate' or a previous solution")


def interpolated_guess(model, tr: Transcription) -> GuessPair:
    """The geodesic from the start to the final configuration; muscles isometric."""
    problem = tr.problem
    finals = problem.terms_of(FinalConfiguration)
    if not finals:
        raise OCPError("an interpolated guess needs a final configuration term",
                       file=problem.source, field="guess.kind", value="interpolate",
                       valid="'forward', or add a final configuration")
    q1 = np.asarray(finals[0].configuration, dtype=float)
    s = np.linspace(0.0, 1.0, tr.N + 1)
    q = np.array([pin.interpolate(model.pin, tr.q_start, q1, float(si)) for si in s])
    levels, tau = guess_levels(tr)
    n = tr.N + 1
    if tr.nm:
        dl = np.array([tr.muscles.isometric_states(qi, levels, problem.muscle.smooth)
                       for qi in q])
        act = np.tile(levels, (n, 1))
    else:
        dl = act = np.zeros((n, 0))
    return guess_trajectory(model, tr, q, dl, np.zeros_like(dl), act), np.tile(tau, (n, 1))


def previous_guess(model, tr: Transcription, path: Path) -> GuessPair:
    """A previous solution.npz (and its controls.npz), resampled onto the nodes.

    With activation dynamics the guess's activation (the excitation of the start point,
    :func:`start_point`) is the previous solution's excitation where it has one."""
    z = load_npz(path, ("t_s", "q", "dl_cc_m", "v_cc_m_s", "activation"))
    if tr.ne and "excitation" in z:
        z["activation"] = z["excitation"]
    t_old = np.asarray(z["t_s"], dtype=float)
    if z["q"].ndim != 2 or z["q"].shape[1] != tr.nq or z["q"].shape[0] != t_old.size:
        raise OCPError("the previous result does not match the model", file=path,
                       field="q", value=z["q"].shape, valid=f"(n, {tr.nq})")
    for k in ("dl_cc_m", "v_cc_m_s", "activation"):
        if z[k].ndim != 2 or z[k].shape != (t_old.size, tr.nm):
            raise OCPError("the previous result does not match the muscle set", file=path,
                           field=k, value=z[k].shape, valid=f"({t_old.size}, {tr.nm})")
    if t_old.size < 2 or not np.all(np.diff(t_old) > 0):
        raise OCPError("the previous result's times do not increase", file=path,
                       field="t_s", value=t_old[:5].tolist(), valid="increasing times")
    for k in ("t_s", "q", "dl_cc_m", "v_cc_m_s", "activation"):
        if not np.all(np.isfinite(z[k])):
            raise OCPError("the previous result holds non-finite values", file=path,
                           field=k, value="NaN/inf", valid="finite numbers")
    tau_old = np.zeros((t_old.size, tr.nu))
    ctrl = path.with_name("controls.npz")
    if tr.nu and ctrl.is_file():
        c = load_npz(ctrl, ("tau",))
        if c["tau"].shape == (t_old.size, tr.nu):
            tau_old = c["tau"]
    t_new = np.clip(tr.h * np.arange(tr.N + 1), t_old[0], t_old[-1])
    idx = np.clip(np.searchsorted(t_old, t_new, side="right") - 1, 0, t_old.size - 2)
    s = (t_new - t_old[idx]) / (t_old[idx + 1] - t_old[idx])
    q = np.array([pin.interpolate(model.pin, z["q"][i], z["q"][i + 1], float(si))
                  for i, si in zip(idx, s, strict=True)])

    def lin(a):
        return a[idx] + (a[idx + 1] - a[idx]) * s[:, None]

    return guess_trajectory(model, tr, q, lin(z["dl_cc_m"]), lin(z["v_cc_m_s"]),
                            lin(z["activation"])), lin(tau_old)


def guess_trajectory(model, tr: Transcription, q, dl, vcc, act) -> Trajectory:
    """A guess's :class:`~musclefinger.dynamics.trajectory.Trajectory` from its nodes'
    configurations ``q``, CC states ``dl`` [m], CC velocities ``vcc`` [m/s] and
    activations ``act`` (velocities, energies and the MTC's numbers zero; the fingertip
    from the configurations)."""
    n = q.shape[0]
    zeros = np.zeros(n)
    tip = None
    if model.fingertip_frame:
        mdl = model.pin
        data = mdl.createData()
        fid = model.frame_id(model.fingertip_frame)
        tip = np.empty((n, 3))
        for i in range(n):
            pin.framesForwardKinematics(mdl, data, q[i])
            tip[i] = data.oMf[fid].translation
    nm = tr.nm
    return Trajectory(model=model.name, integrator="guess", t_s=tr.h * np.arange(n), q=q,
                      v=np.zeros((n, model.nv)), activation=act, dl_cc_m=dl, v_cc_m_s=vcc,
                      l_mtc_m=np.zeros((n, nm)), f_mtc_n=np.zeros((n, nm)), kinetic_j=zeros,
                      potential_j=zeros, work_j=zeros, fingertip_m=tip,
                      muscle_names=tr.muscles.names if nm else (), dt_s=tr.h)
