"""Profile the forward step (and the OCP's stage functions) block by block, from the finger
to myoHand, with MuJoCo's Euler step timed beside it; prints one JSON object.

Models: the paper's ``finger``, the seven-muscle ``index7``, MyoSuite's ``myofinger`` and
``myohand`` (the last two need the ``myo`` extra). Each is set up as ``musclefinger
simulate NAME`` does (``finger``, ``myofinger``, ``myohand``: the experiment's muscles and
activations, :data:`musclefinger.experiments.STIMULATED`; ``index7``: FDP and FDS at A = 1,
the others at A0, at h = 5e-5 s), and measured with the package's own functions, never
re-implemented:

* ``summary``: per model the headline numbers: the step (virtual machine, compiled), the
  run per step, MuJoCo's Euler step and the ratios, the time to the first step;

* ``sizes``: nq, nv, muscles, wraps (by kind), and the MuJoCo twin's sizes;
* ``setup``: the set-up split (load the model, the muscles, the CasADi mirror, the
  discrete mechanics with the muscles' CasADi form, the integrator's small functions, the
  definition key, the step function built cold (disk cache off) and loaded from the disk
  cache, the deep fallback likewise, the chunk map, compilation or the compiled library's
  load where used, the start state), and the path of ``musclefinger simulate`` up to its
  first step with the disk cache as it is (``time_to_first_step_s``);
* ``blocks``: per evaluation at postures of the run (medians of ``repeat`` samples, us):
  kinematics (Pinocchio's ``framesForwardKinematics``, which the numeric tendon paths
  call, and ``forwardKinematics``; the CasADi mirror's placements), the tendon paths
  numeric (``MuscleSet.lengths`` and ``length_jacobian``: all tendons, wraps included) and
  in CasADi (lengths, their Jacobian, the generalised muscle force), the energies and the
  mass matrix (Pinocchio; the mirror's ``lagrangian_gradient``, which the step calls), the
  step's pieces (``VariationalStep._iteration_functions``: the DEL residual, the residual
  with its Jacobian, the MTC lengths at q(n+1), one safeguarded Newton step of the
  muscles; ``_finish`` and ``_node``: the outputs of a step), the linear solve (numpy and
  SciPy on the DEL Jacobian, and the step's unrolled LU in CasADi), the whole step (the
  fused step function, in the virtual machine and compiled, evaluated in place as the
  integrator's chunks do, and called from Python); the agreement of each block's values
  with numeric Pinocchio or with a finite difference;
* ``newton``: iterations per step over a short run stepped one step at a time (the fast
  step's fixed counts; the DEL and muscle iterations the step's own iteration needs to
  reach the acceptance tolerance, mean and max; the steps that went to the fallbacks);
* ``runs``: the integrator's own run of the experiment (``VariationalIntegrator.run``,
  the virtual machine, and compiled where available): wall time per step, split into the
  chunk calls of accepted steps, the chunk calls of steps recomputed after a fallback,
  the fallbacks, the chunk maps' creation and the Python overhead (the rest), and the
  run's energy balance (:func:`musclefinger.balance`);
* ``expression_sizes``: SX instructions, nodes and work-vector size of the step, its
  pieces, the coupled residual and its Jacobian, the tendon functions and one wrap of
  every kind (:func:`musclefinger.muscles.wrapping.wrap_segment` on symbols);
* ``mujoco``: MuJoCo's Euler step (``mj_step``) of the same MJCF file
  (``mujoco.MjModel.from_xml_path``, as ``bench_mjcf.py``), and its kinematics and
  tendon stages, timed in the same rounds as ours (interleaved), with the per-round
  ratios' medians; the paper's finger and index7 have no MJCF twin and are compared with
  myoFinger's step (a reference, a different model);
* ``profile``: the step's time as a partition by its pieces (``step_profile``: each piece
  of the fused step, the functions its SX inlines, timed alone in the virtual machine
  and multiplied by the number of times the step evaluates it; the shares sum to 1),
  the three largest per model, and the run-level split (accepted chunk calls, steps
  recomputed after a fallback, fallbacks, Python);
* ``ocp``: the stage functions of the default grasp (finger, 101 nodes) and of the locked
  ``examples/myohand_pinch.toml`` in CasADi's virtual machine
  (:func:`musclefinger.ocp.assembly.stage_derivatives` as assembled by
  :class:`musclefinger.ocp.dmocc.DMOCC`, timed mapped over their stages as
  ``bench_stages.py`` does), per stage and per kind, and one evaluation of the NLP's
  Lagrangian Hessian, constraint Jacobian and constraints.

The profile's blocks are the step's pieces as the step evaluates them; a piece that
cannot be isolated further without changing the package (the kinematics inside the DEL
residual and inside the tendon paths, the Hill curves inside the muscles' Newton step,
the muscle lengths inside the generalised force) is timed as the smallest function
containing it, and ``notes`` says so. The fused step merges common subexpressions
(``casadi.cse``: e.g. the kinematics and MTC lengths at q(n+1) shared by the muscles'
iteration and the outputs), so it is cheaper than the sum of its pieces (the *composed*
step); both are given, and the composed step evaluated one piece after another is
checked against the fused one.

Compiled step functions: compiled (and cached) where the step has at most
``--compile-limit`` SX instructions, else only loaded if the disk cache already holds
them (``runs.compiled.source`` says which); myoHand's step is not compiled here.

    python scripts/bench/bench_hand.py [--models finger index7 myofinger myohand]
        [--quick] [--repeat 15] [--no-ocp] [--out FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.metadata as md
import json
import os
import platform
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import scipy.linalg

import musclefinger as mf
from musclefinger import codegen
from musclefinger.codegen import (
    cached_function,
    compiled_function,
    has_compiler,
    load_compiled,
)
from musclefinger.dynamics.discrete import DiscreteMechanics
from musclefinger.dynamics.scales import momentum_scale
from musclefinger.dynamics.schedules import activation_on_grid
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.dynamics.variational_step import _BIG, _lu_solver
from musclefinger.experiments import DEFAULT_DT_S, EXPERIMENTS, STIMULATED
from musclefinger.fileio import atomic_write_json
from musclefinger.model.myo import myo_available, myo_model_path
from musclefinger.muscles.wrapping import SymbolicOps, wrap_segment
from musclefinger.ocp.dmocc import DMOCC, load_checked_problem, load_problem_models
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.symbolic import SymbolicModel

ROOT = Path(__file__).resolve().parents[2]
PINCH = ROOT / "examples" / "myohand_pinch.toml"
MODELS = ("finger", "index7", "myofinger", "myohand")
MJCF_MODELS = ("myofinger", "myohand")
#: the muscles at A = 1 where the package's experiments do not say (index7: its long
#: flexors, as the index flexors of ``musclefinger simulate myohand``)
FLEXORS = {**STIMULATED, "index7": ("FDP", "FDS")}
#: steps [s] where the experiments set none: index7's flexors (144 N each, 13 times the
#: finger's) at A = 1 throw the finger so fast that the step fails at 4.5 ms with h = 1e-4 s
DT_S = {**DEFAULT_DT_S, "index7": 5e-5}
#: duration of the forward run [s] (the experiments' own) and the quick run's
QUICK_T_END_S = {"finger": 0.005, "index7": 0.005, "myofinger": 0.01, "myohand": 0.01}
#: largest step function compiled here (SX instructions); larger only if already cached
COMPILE_LIMIT = 60000
#: smallest wall time of one timing sample [s] (short calls are repeated within it)
SAMPLE_S = 2e-3
T = time.perf_counter


# ------------------------------------------------------------------------------------------
# timing helpers
# ------------------------------------------------------------------------------------------
class Call:
    """A CasADi function evaluated in place on numpy buffers, as the integrator's chunks
    are (``Function.buffer``: no conversion, no Python per call beyond the trigger)."""

    def __init__(self, fn: ca.Function, *args) -> None:
        self.fn = fn
        self.buf, self.trigger = fn.buffer()
        self.args = []
        for i in range(fn.n_in()):
            a = np.zeros(fn.nnz_in(i))
            self.args.append(a)
            self.buf.set_arg(i, memoryview(a))
        self.res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))
        for i, a in enumerate(args):
            self.set(i, a)

    def set(self, i: int, value) -> None:
        """Set input ``i`` (a dense array, column-major for matrices)."""
        v = np.asarray(value, dtype=float).reshape(-1, order="F")
        if v.size != self.args[i].size:
            raise ValueError(f"{self.fn.name()} input {i}: {v.size} values for "
                             f"{self.args[i].size}")
        self.args[i][:] = v

    def __call__(self) -> list[np.ndarray]:
        self.trigger()
        return self.res

    def dense(self, i: int) -> np.ndarray:
        """Output ``i`` as a dense matrix (its sparsity applied)."""
        return np.asarray(ca.DM(self.fn.sparsity_out(i), self.res[i]))


def per_call(f, repeat: int) -> float:
    """Median wall time of one call of ``f()`` [s] over ``repeat`` samples (a sample
    repeats short calls to last at least :data:`SAMPLE_S`)."""
    f()
    t0 = T()
    f()
    one = T() - t0
    inner = max(1, int(SAMPLE_S / max(one, 1e-8)))
    samples = []
    for _ in range(repeat):
        t0 = T()
        for _ in range(inner):
            f()
        samples.append((T() - t0) / inner)
    return float(np.median(samples))


def paired(ours, peer, repeat: int) -> dict:
    """Time ``ours()`` and ``peer()`` in alternating rounds; medians [us] and the median of
    the per-round ratios ours / peer (the machine's load moves both alike)."""
    a, b = [], []
    for _ in range(repeat):
        a.append(per_call(ours, 1))
        b.append(per_call(peer, 1))
    ratios = np.array(a) / np.array(b)
    return {"ours_us": 1e6 * float(np.median(a)), "peer_us": 1e6 * float(np.median(b)),
            "ratio": float(np.median(ratios)), "ratio_min": float(ratios.min()),
            "ratio_max": float(ratios.max()), "rounds": repeat}


def sizes_of(fn: ca.Function) -> dict:
    """SX instructions, nodes and work-vector size of a function."""
    return {"instructions": int(fn.n_instructions()), "nodes": int(fn.n_nodes()),
            "work": int(fn.sz_w())}


@contextlib.contextmanager
def no_disk_cache():
    """The package's disk cache switched off (``MUSCLEFINGER_CACHE_DIR=""``) meanwhile."""
    old = os.environ.get("MUSCLEFINGER_CACHE_DIR")
    os.environ["MUSCLEFINGER_CACHE_DIR"] = ""
    try:
        yield
    finally:
        if old is None:
            del os.environ["MUSCLEFINGER_CACHE_DIR"]
        else:
            os.environ["MUSCLEFINGER_CACHE_DIR"] = old


def load_average() -> list[float]:
    return [float(x) for x in os.getloadavg()]


# ------------------------------------------------------------------------------------------
# set-up
# ------------------------------------------------------------------------------------------
@dataclass
class Setup:
    """One model set up as its experiment, with the integrator's pieces and its twin."""

    name: str
    model: object
    muscles: object
    schedule: object
    dt_s: float
    t_end_s: float
    sym: SymbolicModel
    dm: DiscreteMechanics
    vi: VariationalIntegrator
    times: dict
    compiled: dict
    mujoco: object = None
    notes: list = field(default_factory=list)
    #: (X, A): the state and inputs of the run at which the step's blocks are timed
    block_state: tuple | None = None


def schedule_of(name: str, muscles) -> mf.ActivationSchedule:
    """The experiment's constant activations: :data:`FLEXORS` at 1, the others at A0 (as
    :func:`musclefinger.experiments.prepare_experiment` sets them)."""
    on = np.array([m.name in FLEXORS[name] for m in muscles.muscles])
    if not on.any():
        raise LookupError(f"none of {FLEXORS[name]} among the muscles of {name}")
    levels = np.where(on, 1.0, [m.hill.a0 for m in muscles.muscles])
    return mf.ActivationSchedule.constant(levels, muscles.hill)


def prepare(name: str, *, quick: bool = False, compile_limit: int = COMPILE_LIMIT,
            first_step: bool = True, use_compiled: bool = True) -> Setup:
    """Set ``name`` up block by block, timing each block of the set-up.

    ``first_step``: also time the path of ``musclefinger simulate`` up to its first step
    (a fresh model, muscle set and integrator, the disk cache as it is).
    ``use_compiled``: look for (and below ``compile_limit`` instructions build) the
    compiled step; without it only the virtual machine is measured.
    """
    times: dict[str, float] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # myo-sim's empty attach prefix
        t0 = T()
        model = mf.load_model(name)
        times["load_model_s"] = T() - t0
        t0 = T()
        muscles = mf.load_muscles(model, name)
        times["load_muscles_s"] = T() - t0
    schedule = schedule_of(name, muscles)
    dt = DT_S.get(name, 1e-4)
    t_end = QUICK_T_END_S[name] if quick else EXPERIMENTS.get(name, (0.05,))[0]
    t0 = T()
    sym = SymbolicModel(model.pin)
    times["symbolic_model_s"] = T() - t0
    t0 = T()
    muscles.with_symbolic(sym)
    times["symbolic_muscles_s"] = T() - t0  # built again inside the mechanics below
    t0 = T()
    dm = DiscreteMechanics(sym, muscles)
    times["discrete_mechanics_s"] = T() - t0
    t0 = T()
    vi = VariationalIntegrator(model, muscles, dt, sym=sym, mechanics=dm, compile=False)
    times["integrator_functions_s"] = T() - t0
    t0 = T()
    key = vi.definition_key
    times["definition_key_s"] = T() - t0
    t0 = T()
    vi._iteration_functions  # noqa: B018 (built on first use)
    times["iteration_functions_s"] = T() - t0
    with no_disk_cache():
        t0 = T()
        step = vi.step
        times["step_build_cold_s"] = T() - t0
        t0 = T()
        deep = vi.step_deep
        times["step_deep_build_cold_s"] = T() - t0
    # the disk cache: store them if absent (as a first run would), then time a load
    for fname, fn in (("vi_step", step), ("vi_step_deep", deep)):
        cached_function(fname, key, lambda fn=fn: fn)
        t0 = T()
        cached_function(fname, key, lambda: None)
        times[f"{fname.replace('vi_', '')}_cache_load_s"] = T() - t0
    buf, trig = step.buffer()  # the first evaluation allocates the virtual machine's work
    xin, ain = np.zeros(vi.layout.nx), np.zeros(vi.layout.na)
    xo, yo = np.zeros(vi.layout.nx), np.zeros(vi.layout.ny)
    for i, a in enumerate((xin, ain)):
        buf.set_arg(i, memoryview(a))
    for i, r in enumerate((xo, yo)):
        buf.set_res(i, memoryview(r))
    t0 = T()
    trig()
    times["step_first_evaluation_s"] = T() - t0
    t0 = T()
    vi._chunk_fn(min(vi.chunk, int(round(t_end / dt))), False)
    times["chunk_map_s"] = T() - t0
    compiled = {"compiler": has_compiler(), "instructions": int(step.n_instructions()),
                "limit": compile_limit, "source": "none", "time_s": 0.0}
    if not use_compiled:
        compiled.update(source="not asked for", available=False)
    elif has_compiler():
        t0 = T()
        fn = load_compiled("vi_step", key)
        if fn is not None:
            compiled.update(source="cache", time_s=T() - t0)
        elif step.n_instructions() <= compile_limit:
            t0 = T()
            fn = compiled_function(step, key=key)
            compiled.update(source="compiled" if fn is not None else "failed",
                            time_s=T() - t0)
        else:
            compiled["source"] = "skipped: not cached and above the limit"
        compiled["available"] = fn is not None
        if fn is not None:  # the size of its machine code (the library on disk)
            lib = codegen._library("vi_step", key, None, codegen.cache_dir(),
                                   codegen.compiler())
            compiled["library_bytes"] = lib.stat().st_size if lib.is_file() else None
    else:
        compiled["available"] = False
    acts0 = activation_on_grid(schedule, len(muscles), np.zeros(1))[0]
    t0 = T()
    vi.initial_state(model.neutral(), acts0)
    times["initial_state_s"] = T() - t0
    times["total_s"] = float(sum(v for k, v in times.items() if k != "step_cache_load_s"
                                 and k != "step_deep_cache_load_s"))
    setup = Setup(name, model, muscles, schedule, dt, t_end, sym, dm, vi, times, compiled)
    setup.notes.append("setup.symbolic_muscles_s is contained in discrete_mechanics_s (the "
                       "mechanics build the muscles' CasADi form again); total_s sums the "
                       "cold builds, not the cache loads")
    if first_step:
        times["time_to_first_step"] = time_to_first_step(name, dt)
    if name in MJCF_MODELS:
        setup.mujoco = mujoco_twin(setup)
    return setup


def time_to_first_step(name: str, dt: float) -> dict:
    """``musclefinger simulate NAME`` up to its first step: a fresh model, muscle set and
    integrator (``compile="auto"``, the disk cache as it is), one step run."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = T()
        model = mf.load_model(name)
        muscles = mf.load_muscles(model, name)
        out["model_and_muscles_s"] = T() - t0
    t0 = T()
    vi = VariationalIntegrator(model, muscles, dt)
    out["integrator_s"] = T() - t0
    t0 = T()
    traj = vi.run(schedule_of(name, muscles), dt)
    out["first_run_s"] = T() - t0
    out["compiled"] = bool(traj.info["compiled"])
    out["total_s"] = out["model_and_muscles_s"] + out["integrator_s"] + out["first_run_s"]
    return out


@dataclass
class Twin:
    """MuJoCo's model and data of an MJCF model, with the experiment's controls."""

    model: object
    data: object
    ctrl: np.ndarray
    joints: list  # (qpos address, dof address, our idx_q, our idx_v)


def mujoco_twin(setup: Setup) -> Twin:
    """MuJoCo's model of the same file (``MjModel.from_xml_path``, as bench_mjcf.py), Euler,
    at the experiment's step, its muscles' controls those of the experiment."""
    import mujoco

    mj = mujoco.MjModel.from_xml_path(str(setup.model.source))
    mj.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    mj.opt.timestep = setup.dt_s
    data = mujoco.MjData(mj)
    ctrl = np.zeros(mj.nu)
    levels = dict(zip(setup.muscles.names, setup.schedule.levels, strict=True))
    for i in range(mj.nu):
        ctrl[i] = levels.get(mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, i), 0.0)
    joints = []
    for j in range(mj.njnt):
        jm = setup.model.pin.joints[setup.model.joint_id(
            mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j))]
        joints.append((int(mj.jnt_qposadr[j]), int(mj.jnt_dofadr[j]), int(jm.idx_q),
                       int(jm.idx_v)))
    return Twin(mj, data, ctrl, joints)


# ------------------------------------------------------------------------------------------
# stepping one step at a time: the states of a short run and the Newton iterations
# ------------------------------------------------------------------------------------------
def run_inputs(setup: Setup, n_steps: int):
    """The integrator's inputs of a run of ``n_steps`` (activations, no torques, no
    wrenches) and its start state, as :meth:`VariationalIntegrator.run` forms them."""
    vi = setup.vi
    t = vi.h * np.arange(n_steps + 1)
    acts = activation_on_grid(setup.schedule, vi.nm, t)
    taus = np.zeros((t.size, vi.nv))
    X0 = vi.initial_state(setup.model.neutral(), acts[0], tau0_nm=taus[0])
    xs = vi.layout.x_slices()
    X0[xs["s"]] = momentum_scale(vi.h, vi.tau_scale_nm, taus, X0[xs["p"]])
    return X0, np.ascontiguousarray(np.hstack([acts, taus]))


def needed_iterations(setup: Setup, X: np.ndarray, A: np.ndarray, cap: int = 50) -> dict:
    """Iterations the step's own iteration needs at state X to reach the tolerance.

    DEL: from the predictor, one Newton step with the exact Jacobian and chord steps with
    it (as the fast step), counted until the scaled DEL residual is <= tol, and the same
    with a fresh Jacobian every step (exact Newton). Muscles: at the DEL solution, the
    safeguarded Newton steps (``muscle_newton``) until every scaled force-balance residual
    of the coupled step residual (``VariationalStep.residual``) is <= tol.
    """
    vi = setup.vi
    xs = vi.layout.x_slices()
    jac, res, lengths, newton = vi._iteration_functions
    s = float(X[xs["s"]][0])
    u0 = 2 * X[xs["u"]] - X[xs["u_prev"]]

    def del_res(u):
        return np.asarray(res(u, X)).reshape(-1)

    out = {}
    for mode in ("chord", "newton"):
        u = u0.copy()
        r, J = (np.asarray(v) for v in jac(u, X))
        r = r.reshape(-1)
        lu = scipy.linalg.lu_factor(J)
        k = 0
        while np.max(np.abs(r)) / s > vi.tol and k < cap:
            if mode == "newton" and k:
                r, J = (np.asarray(v) for v in jac(u, X))
                r = r.reshape(-1)
                lu = scipy.linalg.lu_factor(J)
            u = u - scipy.linalg.lu_solve(lu, r)
            r = del_res(u)
            k += 1
        out[f"del_{mode}"] = k
    if not vi.nm:
        out["muscle"] = 0
        return out
    par = np.asarray(vi._pars(X, A)).reshape(-1)
    l1 = lengths(u, X)
    v = 2 * X[xs["v"]] - X[xs["v_prev"]]
    lo, hi, dx = -_BIG * np.ones(vi.nm), _BIG * np.ones(vi.nm), _BIG * np.ones(vi.nm)
    nv, nm = vi.nv, vi.nm
    k = 0
    while k < cap:
        dl1 = vi._dl_next(X[xs["dl"]], X[xs["v"]], v)
        r = np.asarray(vi.residual(np.concatenate([u, dl1, v]), par)).reshape(-1)
        if np.max(np.abs(r[nv:nv + nm])) <= vi.tol:
            break
        v, lo, hi, dx = (np.asarray(x).reshape(-1) for x in newton(v, lo, hi, dx, l1, X, A))
        k += 1
    out["muscle"] = k
    return out


def step_through(setup: Setup, n_steps: int) -> dict:
    """A run stepped one step at a time with the fast step (virtual machine), redone by the
    integrator's fallbacks where the step is not accepted (as the run does); at every
    step the iterations the step's own iteration needs. Returns the states, the inputs
    and the counts."""
    vi = setup.vi
    X0, ins = run_inputs(setup, n_steps)
    step = Call(vi.step, X0, ins[1])
    states, qs, counts, fallbacks = [X0.copy()], [X0[:vi.nq].copy()], [], 0
    X = X0.copy()
    for n in range(n_steps):
        counts.append(needed_iterations(setup, X, ins[n + 1]))
        step.set(0, X)
        step.set(1, ins[n + 1])
        xn, y = (r.copy() for r in step())
        if not vi._residuals(y[:, None])[0] <= vi.tol:
            xn, y = vi._redo(X, ins[n + 1])
            fallbacks += 1
        X = xn
        states.append(X.copy())
        qs.append(X[:vi.nq].copy())
    vi.fallback_steps = vi.rootfinder_steps = 0  # _redo counted ours
    fixed = {"del": vi.del_iterations, "muscle": vi.muscle_iterations if vi.nm else 0}
    summary = {"steps": n_steps, "fixed_del_iterations": fixed["del"],
               "fixed_muscle_iterations": fixed["muscle"], "fallback_steps": fallbacks}
    for key in ("del_chord", "del_newton", "muscle"):
        vals = np.array([c[key] for c in counts])
        summary[f"{key}_mean"] = float(vals.mean())
        summary[f"{key}_max"] = int(vals.max())
    summary["steps_needing_more_del"] = int(sum(c["del_chord"] > fixed["del"]
                                                for c in counts))
    summary["steps_needing_more_muscle"] = int(sum(c["muscle"] > fixed["muscle"]
                                                   for c in counts))
    summary["iterations_per_step"] = [{"del_chord": c["del_chord"], "muscle": c["muscle"]}
                                      for c in counts]
    return {"states": states, "inputs": ins, "q": np.array(qs), "summary": summary}


# ------------------------------------------------------------------------------------------
# blocks
# ------------------------------------------------------------------------------------------
def postures(setup: Setup, n: int, seed: int = 0) -> list[np.ndarray]:
    """Seeded postures near the neutral one (tangent steps of up to 0.3 rad per dof,
    clipped to finite joint limits)."""
    rng = np.random.default_rng(seed)
    mdl = setup.model.pin
    out = []
    for _ in range(n):
        q = pin.integrate(mdl, setup.model.neutral(), rng.uniform(-0.3, 0.3, mdl.nv))
        lo, hi = mdl.lowerPositionLimit, mdl.upperPositionLimit
        ok = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1e3)
        for j in mdl.joints[1:]:  # clip one-dof joints only (quaternions stay unit)
            if j.nq == 1 and ok[j.idx_q]:
                q[j.idx_q] = np.clip(q[j.idx_q], lo[j.idx_q], hi[j.idx_q])
        out.append(q)
    return out


def kinematics_functions(sym: SymbolicModel):
    """The mirror's forward kinematics: every joint's placement (``forwardKinematics``) and
    every frame's (``framesForwardKinematics``), each one CasADi function of q."""
    q = ca.SX.sym("q", sym.nq)
    kin = sym.kinematics_sx(q)
    joints = [kin.joint_placement(i) for i in range(sym.njoints)]
    frames = [kin.frame_placement(f) for f in range(sym.nframes)]

    def flat(pl):
        return ca.vertcat(*[ca.vertcat(ca.vec(r), p) for r, p in pl])

    return (ca.Function("joint_placements", [q], [ca.densify(flat(joints))]),
            ca.Function("frame_placements", [q], [ca.densify(flat(frames))]))


def pin_flat(placements) -> np.ndarray:
    return np.concatenate([np.concatenate([np.asarray(m.rotation).reshape(-1, order="F"),
                                           np.asarray(m.translation)]) for m in placements])


def wrap_kinds(muscles) -> dict[tuple, int]:
    """Count of the muscles' wraps by (kind, side point, inside flag)."""
    kinds: dict[tuple, int] = {}
    for k, m in enumerate(muscles.muscles):
        for i, p in enumerate(m.points):
            if isinstance(p, mf.WrapSurface):
                key = (p.kind, bool(p.side_frame), muscles._inside[k].get(i))
            elif isinstance(p, mf.WrapCylinder):
                key = ("always-on cylinder", False, None)
            elif isinstance(p, mf.Pulley):
                key = ("pulley", False, None)
            else:
                continue
            kinds[key] = kinds.get(key, 0) + 1
    return kinds


def wrap_instructions(kind: str, side: bool, inside) -> int | None:
    """SX instructions of one conditional wrap of a kind (wrap_segment on symbols)."""
    if kind not in ("sphere", "cylinder"):
        return None
    x0, x1, c, s = (ca.SX.sym(n, 3) for n in ("x0", "x1", "c", "s"))
    r = ca.SX.sym("R", 3, 3)
    rot = [[r[i, j] for j in range(3)] for i in range(3)]
    state, t0, t1, wlen = wrap_segment(SymbolicOps, tuple(x0[i] for i in range(3)),
                                       tuple(x1[i] for i in range(3)),
                                       tuple(c[i] for i in range(3)), rot, 0.01, kind,
                                       tuple(s[i] for i in range(3)) if side else None,
                                       inside=inside)
    fn = ca.Function("wrap", [x0, x1, c, r, s], [ca.vertcat(state, *t0, *t1, wlen)])
    return int(fn.n_instructions())


def linear_solve_function(nv: int, solves: int) -> ca.Function:
    """The step's unrolled LU of the DEL Jacobian and ``solves`` solves with it."""
    J = ca.SX.sym("J", nv, nv)
    rs = [ca.SX.sym(f"r{k}", nv) for k in range(solves)]
    solve = _lu_solver(J)
    return ca.Function("unrolled_lu", [J, *rs], [solve(r) for r in rs])


def measure_blocks(setup: Setup, states: list, inputs: np.ndarray, repeat: int,
                   n_postures: int) -> tuple[dict, dict, dict]:
    """Per-evaluation times [us] of the blocks, their agreement, and expression sizes."""
    vi, dm, sym, muscles, model = setup.vi, setup.dm, setup.sym, setup.muscles, setup.model
    nv, nm = vi.nv, vi.nm
    xs = vi.layout.x_slices()
    mid = len(states) // 2
    X = states[mid]
    A = inputs[min(mid + 1, len(inputs) - 1)]
    q = X[xs["q"]]
    qs = postures(setup, n_postures)
    times, agree, sizes = {}, {}, {}
    cyc = {"i": 0}

    def next_q():
        cyc["i"] = (cyc["i"] + 1) % len(qs)
        return qs[cyc["i"]]

    # kinematics: Pinocchio and the mirror
    data = model.pin.createData()
    times["kinematics_pinocchio_frames_us"] = 1e6 * per_call(
        lambda: pin.framesForwardKinematics(model.pin, data, next_q()), repeat)
    times["kinematics_pinocchio_joints_us"] = 1e6 * per_call(
        lambda: pin.forwardKinematics(model.pin, data, next_q()), repeat)
    fk_j, fk_f = kinematics_functions(sym)
    for label, fn in (("joints", fk_j), ("frames", fk_f)):
        c = Call(fn, q)
        times[f"kinematics_casadi_{label}_us"] = 1e6 * per_call(c, repeat)
        sizes[f"kinematics_{label}"] = sizes_of(fn)
    err = 0.0
    for qq in qs:
        pin.framesForwardKinematics(model.pin, data, qq)
        ref = np.concatenate([pin_flat(data.oMi), pin_flat(data.oMf)])
        ours = np.concatenate([np.asarray(fk_j(qq)).reshape(-1),
                               np.asarray(fk_f(qq)).reshape(-1)])
        err = max(err, float(np.abs(ours - ref).max()))
    agree["kinematics_vs_pinocchio"] = err

    # energies and mass matrix: Pinocchio and the mirror (lagrangian_gradient: the step's)
    v = 0.1 * np.ones(nv)

    def pin_energies():
        qq = next_q()
        pin.crba(model.pin, data, qq)
        pin.computeKineticEnergy(model.pin, data, qq, v)
        pin.computePotentialEnergy(model.pin, data, qq)

    times["energies_mass_pinocchio_us"] = 1e6 * per_call(pin_energies, repeat)
    c = Call(dm.lagrangian_gradient, q, v)
    times["lagrangian_gradient_casadi_us"] = 1e6 * per_call(c, repeat)
    sizes["lagrangian_gradient"] = sizes_of(dm.lagrangian_gradient)
    for fname in ("mass_matrix", "kinetic_energy"):
        fn = getattr(sym, fname)
        c = Call(fn, q) if fname == "mass_matrix" else Call(fn, q, v)
        times[f"{fname}_casadi_us"] = 1e6 * per_call(c, repeat)
        sizes[fname] = sizes_of(fn)
    c = Call(dm.potential_energy, q)
    times["potential_energy_casadi_us"] = 1e6 * per_call(c, repeat)
    err_m = err_t = err_v = 0.0
    for qq in qs:
        m_ref = pin.crba(model.pin, data, qq)
        m_ref = np.triu(m_ref) + np.triu(m_ref, 1).T
        dldq, dldv, m = (np.asarray(x) for x in dm.lagrangian_gradient(qq, v))
        err_m = max(err_m, float(np.abs(m - m_ref).max()))
        err_t = max(err_t, abs(float(sym.kinetic_energy(qq, v))
                               - pin.computeKineticEnergy(model.pin, data, qq, v)))
        err_v = max(err_v, abs(float(dm.potential_energy(qq))
                               - pin.computePotentialEnergy(model.pin, data, qq)))
        err_m = max(err_m, float(np.abs(dldv.reshape(-1) - m_ref @ v).max()))
    agree["mass_matrix_and_dL_dv_vs_crba"] = err_m
    agree["kinetic_energy_vs_pinocchio_j"] = err_t
    agree["potential_energy_vs_pinocchio_j"] = err_v if muscles.passive is None else None

    # tendon paths: numeric (all tendons, wraps included) and CasADi
    if nm:
        smu = dm.muscle_symbolic
        times["tendon_lengths_numeric_us"] = 1e6 * per_call(
            lambda: muscles.lengths(next_q()), repeat)
        times["tendon_jacobian_numeric_us"] = 1e6 * per_call(
            lambda: muscles.length_jacobian(next_q()), repeat)
        times["tendon_paths_numeric_us"] = (times["tendon_lengths_numeric_us"]
                                            + times["tendon_jacobian_numeric_us"])
        f_test = np.linspace(1.0, 10.0, nm)
        dl = X[xs["dl"]]
        for label, fn, args in (("tendon_lengths", smu.lengths, (q,)),
                                ("tendon_jacobian", smu.length_jacobian, (q,)),
                                ("tendon_generalized_force", smu.generalized_force,
                                 (q, f_test)),
                                ("muscle_generalized_force_Q", dm.generalized_force,
                                 (q, dl))):
            c = Call(fn, *args)
            times[f"{label}_casadi_us"] = 1e6 * per_call(c, repeat)
            sizes[label] = sizes_of(fn)
        err_l = err_j = err_q = 0.0
        for qq in qs:
            err_l = max(err_l, float(np.abs(np.asarray(smu.lengths(qq)).reshape(-1)
                                            - muscles.lengths(qq)).max()))
            err_j = max(err_j, float(np.abs(np.asarray(smu.length_jacobian(qq))
                                            - muscles.length_jacobian(qq)).max()))
            err_q = max(err_q, float(np.abs(
                np.asarray(smu.generalized_force(qq, f_test)).reshape(-1)
                - muscles.generalized_force(qq, f_test)).max()))
        agree["tendon_lengths_casadi_vs_numeric_m"] = err_l
        agree["tendon_jacobian_casadi_vs_numeric_m"] = err_j
        agree["generalized_force_casadi_vs_numeric_nm"] = err_q

    # the step's pieces, at a state of the run
    jac, res, lengths, newton = vi._iteration_functions
    u = X[xs["u"]].copy()  # the last step's increment: a realistic point
    c_res = Call(res, u, X)
    c_jac = Call(jac, u, X)
    times["del_residual_us"] = 1e6 * per_call(c_res, repeat)
    times["del_residual_and_jacobian_us"] = 1e6 * per_call(c_jac, repeat)
    times["del_jacobian_us"] = max(times["del_residual_and_jacobian_us"]
                                   - times["del_residual_us"], 0.0)
    sizes["del_residual"] = sizes_of(res)
    sizes["del_residual_and_jacobian"] = sizes_of(jac)
    c_jac()
    J = c_jac.dense(1)
    r = c_jac.dense(0).reshape(-1)
    eps = 1e-7
    fd = np.column_stack([(np.asarray(res(u + eps * e, X)) - np.asarray(res(u - eps * e, X)))
                          .reshape(-1) / (2 * eps) for e in np.eye(nv)])
    agree["del_jacobian_vs_central_difference_rel"] = float(
        np.abs(J - fd).max() / max(np.abs(J).max(), 1e-300))
    times["linear_solve_numpy_us"] = 1e6 * per_call(lambda: np.linalg.solve(J, r), repeat)

    def lu():
        f = scipy.linalg.lu_factor(J, check_finite=False)
        scipy.linalg.lu_solve(f, r, check_finite=False)

    times["linear_solve_scipy_lu_us"] = 1e6 * per_call(lu, repeat)
    ulu = linear_solve_function(nv, vi.del_iterations)
    c = Call(ulu, J, *([r] * vi.del_iterations))
    times["linear_solve_unrolled_lu_casadi_us"] = 1e6 * per_call(c, repeat)
    sizes["unrolled_lu_and_solves"] = sizes_of(ulu)
    agree["unrolled_lu_vs_numpy_rel"] = float(
        np.abs(c.dense(0).reshape(-1) - np.linalg.solve(J, r)).max()
        / max(np.abs(np.linalg.solve(J, r)).max(), 1e-300))
    if nm:
        l1 = np.asarray(lengths(u, X)).reshape(-1)
        c = Call(lengths, u, X)
        times["muscle_lengths_next_us"] = 1e6 * per_call(c, repeat)
        sizes["muscle_lengths_next"] = sizes_of(lengths)
        big = _BIG * np.ones(nm)
        v1 = X[xs["v"]]
        c = Call(newton, v1, -big, big, big, l1, X, A)
        times["muscle_newton_us"] = 1e6 * per_call(c, repeat)
        sizes["muscle_newton"] = sizes_of(newton)
    dl1 = vi._dl_next(X[xs["dl"]], X[xs["v"]], X[xs["v"]])
    c = Call(vi._finish, X, A, u, dl1, X[xs["v"]])
    times["step_finish_us"] = 1e6 * per_call(c, repeat)
    sizes["step_finish"] = sizes_of(vi._finish)
    c = Call(vi._node, X[xs["q"]], X[xs["p"]], X[xs["dl"]])
    times["node_outputs_us"] = 1e6 * per_call(c, repeat)
    sizes["node_outputs"] = sizes_of(vi._node)

    # the whole step: fused, in place (as the chunks), and called from Python
    c_step = Call(vi.step, X, A)
    times["step_vm_us"] = 1e6 * per_call(c_step, repeat)
    times["step_vm_python_call_us"] = 1e6 * per_call(lambda: vi.step(X, A), repeat)
    sizes["step"] = sizes_of(vi.step)
    sizes["step_residual_coupled"] = sizes_of(vi.residual)
    rj = vi.residual.jacobian()
    sizes["step_residual_coupled_jacobian"] = sizes_of(rj)
    if setup.compiled.get("available"):
        fn = load_compiled("vi_step", vi.definition_key)
        c = Call(fn, X, A)
        times["step_compiled_us"] = 1e6 * per_call(c, repeat)
        xo, yo = (x.copy() for x in c())
        c_step()
        agree["compiled_vs_vm_step"] = float(max(np.abs(xo - c_step.res[0]).max(),
                                                 np.abs(yo - c_step.res[1]).max()))
    return times, agree, sizes


def composed_step(setup: Setup, X: np.ndarray, A: np.ndarray) -> dict:
    """The fast step evaluated piece by piece, as its SX inlines them (one DEL residual
    with its Jacobian, the linear solves, the chord residuals, the MTC lengths at q(n+1),
    the muscles' safeguarded Newton steps, the outputs), compared with the fused step."""
    vi = setup.vi
    nm = vi.nm
    xs = vi.layout.x_slices()
    jac, res, lengths, newton = vi._iteration_functions
    u = 2 * X[xs["u"]] - X[xs["u_prev"]]
    r, J = (np.asarray(x) for x in jac(u, X))
    f = scipy.linalg.lu_factor(J)
    u = u - scipy.linalg.lu_solve(f, r.reshape(-1))
    for _ in range(vi.del_iterations - 1):
        u = u - scipy.linalg.lu_solve(f, np.asarray(res(u, X)).reshape(-1))
    v1 = 2 * X[xs["v"]] - X[xs["v_prev"]]
    if nm:
        l1 = lengths(u, X)
        big = _BIG * np.ones(nm)
        lo, hi, dx = -big, big, big
        for _ in range(vi.muscle_iterations):
            v1, lo, hi, dx = (np.asarray(x).reshape(-1)
                              for x in newton(v1, lo, hi, dx, l1, X, A))
    dl1 = vi._dl_next(X[xs["dl"]], X[xs["v"]], v1)
    xn, y = (np.asarray(x).reshape(-1) for x in vi._finish(X, A, u, dl1, v1))
    xf, yf = (np.asarray(x).reshape(-1) for x in vi.step(X, A))
    # y[0:2] are the largest and summed residuals: round-off sized, compared apart
    return {"x_next_max_rel": float(np.abs(xn - xf).max() / max(np.abs(xf).max(), 1e-300)),
            "outputs_max_rel": float(np.abs(y[2:] - yf[2:]).max()
                                     / max(np.abs(yf[2:]).max(), 1e-300)),
            "residual_composed": float(y[0]), "residual_fused": float(yf[0])}


def step_profile(setup: Setup, times: dict) -> dict:
    """The step's time as a partition by its pieces: each piece's virtual-machine time
    (evaluated in place, median) times the number of times the step evaluates it.

    Blocks: the DEL Jacobian (the residual-and-Jacobian function less the residual), the
    DEL residual (once inside the Newton step, once per chord step), the unrolled LU and
    its solves, the MTC lengths at q(n+1), the muscles' Newton steps, and the outputs
    (``_finish``) split by their contents: the muscles' generalised force at q(n+1)
    (lengths, tensions, Q), the rest of the node outputs (``_node``: mass matrix and its
    LDL solve, energies, fingertip, angular momentum), the rest (the slot derivatives
    for p(n+1), the residuals, work and impulse). Their sum is the *composed* step; the
    fused step (one SX function, common subexpressions merged) is cheaper."""
    vi = setup.vi
    nm = vi.nm
    t = times
    q_force = t.get("muscle_generalized_force_Q_casadi_us", 0.0) if nm else 0.0
    blocks = {
        "del_jacobian": t["del_jacobian_us"],
        "del_residual": t["del_residual_us"] * vi.del_iterations,
        "linear_solve": t["linear_solve_unrolled_lu_casadi_us"],
        "muscle_lengths_next": t.get("muscle_lengths_next_us", 0.0),
        "muscle_newton": t.get("muscle_newton_us", 0.0) * (vi.muscle_iterations if nm else 0),
        "generalized_force_at_next_node": min(q_force, t["node_outputs_us"]),
        "node_outputs_rest": max(t["node_outputs_us"] - q_force, 0.0),
        "finish_rest": max(t["step_finish_us"] - t["node_outputs_us"], 0.0),
    }
    total = sum(blocks.values())
    counts = {"del_residual_and_jacobian": 1, "del_residual_chord": vi.del_iterations - 1,
              "unrolled_lu_factorisations": 1, "lu_solves": vi.del_iterations,
              "muscle_lengths_next": 1 if nm else 0,
              "muscle_newton": vi.muscle_iterations if nm else 0, "step_finish": 1}
    return {"composed_us": total, "blocks_us": blocks,
            "shares": {k: v / total for k, v in blocks.items()},
            "calls_per_step": counts,
            "fused_us": t["step_vm_us"], "fused_over_composed": t["step_vm_us"] / total}


# ------------------------------------------------------------------------------------------
# the integrator's run, instrumented from outside
# ------------------------------------------------------------------------------------------
class RunProbe:
    """Times the integrator's CasADi calls during :meth:`VariationalIntegrator.run` (its
    chunk calls, the fallbacks, the creation of the chunk maps) by wrapping the instance's
    ``_chunk_fn`` and ``_redo``; the rest of the run's step wall time is Python."""

    def __init__(self, vi: VariationalIntegrator) -> None:
        self.vi = vi
        self.reset()
        chunk_fn, redo = vi._chunk_fn, vi._redo
        probe = self

        class Timed:
            def __init__(self, fn, n):
                self.fn, self.n = fn, n

            def buffer(self):
                buf, trigger = self.fn.buffer()

                def timed():
                    t0 = T()
                    trigger()
                    probe.chunk_s += T() - t0
                    probe.chunk_steps += self.n

                return buf, timed

        def timed_chunk(n, compiled):
            t0 = T()
            fn = chunk_fn(n, compiled)
            probe.make_s += T() - t0
            return Timed(fn, n)

        def timed_redo(X, act):
            t0 = T()
            out = redo(X, act)
            probe.redo_s += T() - t0
            return out

        vi._chunk_fn, vi._redo = timed_chunk, timed_redo

    def reset(self) -> None:
        self.chunk_s = self.redo_s = self.make_s = 0.0
        self.chunk_steps = 0

    def record(self, traj) -> dict:
        steps = traj.steps
        wall = traj.info["step_wall_time_s"]
        fb = traj.info["fallback_steps"]
        fast_ok = steps - fb
        per_chunk_step = self.chunk_s / max(self.chunk_steps, 1)
        split = {"chunk_calls_accepted": per_chunk_step * fast_ok,
                 "chunk_calls_recomputed": per_chunk_step * (self.chunk_steps - fast_ok),
                 "fallbacks": self.redo_s, "chunk_maps": self.make_s}
        split["python"] = max(wall - sum(split.values()), 0.0)
        total = max(wall, sum(split.values()))
        return {"steps": steps, "wall_s": wall, "per_step_us": 1e6 * wall / steps,
                "steps_computed_by_chunks": self.chunk_steps, "fallback_steps": fb,
                "rootfinder_steps": traj.info["rootfinder_steps"],
                "chunk_call_per_computed_step_us": 1e6 * per_chunk_step,
                "python_overhead_per_step_us": 1e6 * split["python"] / steps,
                "split_s": split, "shares": {k: v / total for k, v in split.items()}}


def measure_runs(setup: Setup, repeat_runs: int, compiled: bool) -> dict:
    """The integrator's run of the experiment: the first (chunk maps, fallback functions
    loaded on first use) and the median of ``repeat_runs`` later ones."""
    vi = setup.vi
    vi.compile = bool(compiled)
    probe = RunProbe(vi)
    t0 = T()
    traj = vi.run(setup.schedule, setup.t_end_s)
    first_wall = T() - t0
    first = probe.record(traj)
    first["run_call_s"] = first_wall
    recs = []
    for _ in range(repeat_runs):
        probe.reset()
        traj = vi.run(setup.schedule, setup.t_end_s)
        recs.append(probe.record(traj))
    order = np.argsort([r["wall_s"] for r in recs])
    median = recs[int(order[len(order) // 2])]
    bal = mf.balance(traj).summary()
    vi._chunk_fn = type(vi)._chunk_fn.__get__(vi)  # undo the probe
    vi._redo = type(vi)._redo.__get__(vi)
    vi.compile = False
    return {"compiled": bool(traj.info["compiled"]), "first": first, "median": median,
            "per_step_us_all": [r["per_step_us"] for r in recs],
            "energy_balance_max_rel": bal["energy_balance_max_rel"],
            "energy_balance_max_abs": bal["energy_balance_max_abs"],
            "energy_scale_j": bal["energy_scale_j"],
            "residual_max": traj.info["residual_max"], "tol": vi.tol,
            "q_final": [float(x) for x in traj.q[-1]], "_traj": traj}


# ------------------------------------------------------------------------------------------
# MuJoCo
# ------------------------------------------------------------------------------------------
def mujoco_calls(twin: Twin, steps: int = 50):
    """Callables: ``steps`` Euler steps from the reset state (timed per step by the
    caller), the kinematics, and kinematics + com + tendons (MuJoCo's tendon stage)."""
    import mujoco

    mj, d = twin.model, twin.data

    def reset():
        mujoco.mj_resetData(mj, d)
        d.ctrl[:] = twin.ctrl

    def run_steps():
        reset()
        for _ in range(steps):
            mujoco.mj_step(mj, d)

    def kinematics():
        mujoco.mj_kinematics(mj, d)

    def tendons():
        mujoco.mj_kinematics(mj, d)
        mujoco.mj_comPos(mj, d)
        mujoco.mj_tendon(mj, d)

    return reset, run_steps, kinematics, tendons


def measure_mujoco(setup: Setup, twin: Twin, times: dict, repeat: int,
                   run_median: dict, run_compiled: dict | None) -> dict:
    """MuJoCo's Euler step and stages beside ours, in alternating rounds."""
    import mujoco

    vi = setup.vi
    steps = 50
    reset, run_steps, kin, ten = mujoco_calls(twin, steps)
    reset()
    for _ in range(20):
        mujoco.mj_step(twin.model, twin.data)
    mj = twin.model
    out = {"file": Path(setup.model.source).name, "nq": mj.nq, "nv": mj.nv, "nu": mj.nu,
           "ntendon": mj.ntendon, "nwrap": mj.nwrap, "ngeom": mj.ngeom,
           "integrator": "Euler", "timestep_s": mj.opt.timestep}
    X, A = setup.block_state
    c_step = Call(vi.step, X, A)
    euler = paired(c_step, run_steps, repeat)
    euler["peer_us"] /= steps
    euler["ratio"] *= steps
    euler["ratio_min"] *= steps
    euler["ratio_max"] *= steps
    out["euler_step_us"] = euler["peer_us"]
    out["vs_step_vm"] = euler
    # the file's own step, 1000 steps from the reset state (joint limits engage)
    own = mujoco.MjModel.from_xml_path(str(setup.model.source))
    own.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    own_data = mujoco.MjData(own)

    def own_steps():
        mujoco.mj_resetData(own, own_data)
        own_data.ctrl[:] = twin.ctrl
        for _ in range(1000):
            mujoco.mj_step(own, own_data)

    out["euler_step_own_timestep_us"] = 1e6 * per_call(own_steps, max(3, repeat // 5)) / 1000
    out["own_timestep_s"] = own.opt.timestep
    if setup.compiled.get("available"):
        c = Call(load_compiled("vi_step", vi.definition_key), X, A)
        comp = paired(c, run_steps, repeat)
        for k in ("peer_us", "ratio", "ratio_min", "ratio_max"):
            comp[k] = comp[k] / steps if k == "peer_us" else comp[k] * steps
        out["vs_step_compiled"] = comp
    data = setup.model.pin.createData()
    qs = postures(setup, 8)
    cyc = {"i": 0}

    def next_q():
        cyc["i"] = (cyc["i"] + 1) % len(qs)
        return qs[cyc["i"]]

    out["vs_kinematics_pinocchio"] = paired(
        lambda: pin.framesForwardKinematics(setup.model.pin, data, next_q()), kin, repeat)
    if vi.nm:
        mus = setup.muscles

        def numeric_tendons():
            qq = next_q()
            mus.lengths(qq)
            mus.length_jacobian(qq)

        out["vs_tendon_paths_numeric"] = paired(numeric_tendons, ten, repeat)
        q = X[vi.layout.x_slices()["q"]]
        c_q = Call(setup.dm.generalized_force, q, X[vi.layout.x_slices()["dl"]])
        out["vs_generalized_force_casadi"] = paired(c_q, ten, repeat)
    # the run per step (fallbacks and Python included) against the Euler step
    for label, rec in (("run_vm", run_median), ("run_compiled", run_compiled)):
        if rec is not None:
            out[f"{label}_per_step_ratio"] = rec["per_step_us"] / out["euler_step_us"]
    return out


def reference_peer(repeat: int) -> dict | None:
    """myoFinger's Euler step (a reference for models with no MJCF twin)."""
    if not myo_available():
        return None
    import mujoco

    mj = mujoco.MjModel.from_xml_path(str(myo_model_path("myofinger")))
    mj.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    d = mujoco.MjData(mj)

    def steps():
        mujoco.mj_resetData(mj, d)
        for _ in range(50):
            mujoco.mj_step(mj, d)

    return {"model": "myofinger", "euler_step_us": 1e6 * per_call(steps, repeat) / 50}


# ------------------------------------------------------------------------------------------
# one model
# ------------------------------------------------------------------------------------------
def measure(setup: Setup, *, repeat: int = 15, repeat_runs: int = 3, newton_steps: int = 50,
            n_postures: int = 8, peer: dict | None = None) -> dict:
    """Everything of one model (see the module docstring); JSON-ready."""
    vi = setup.vi
    load0 = load_average()
    kinds = wrap_kinds(setup.muscles)
    sizes = {"nq": vi.nq, "nv": vi.nv, "muscles": vi.nm,
             "wraps": int(sum(n for (k, *_), n in kinds.items() if k != "pulley")),
             "wraps_by_kind": [{"kind": k, "side_point": s, "inside": i, "count": n}
                               for (k, s, i), n in sorted(kinds.items(), key=str)],
             "joints": [j.shortname() for j in setup.model.pin.joints[1:]],
             "dt_s": vi.h, "run_steps": int(round(setup.t_end_s / vi.h))}
    t0 = T()
    stepped = step_through(setup, min(newton_steps, sizes["run_steps"]))
    newton = stepped["summary"]
    newton["wall_s"] = T() - t0
    mid = len(stepped["states"]) // 2
    setup.block_state = (stepped["states"][mid], stepped["inputs"][mid + 1])
    times, agree, expr = measure_blocks(setup, stepped["states"], stepped["inputs"], repeat,
                                        n_postures)
    for (kind, side, inside), n in kinds.items():
        ins = wrap_instructions(kind, side, inside)
        if ins is not None:
            expr[f"wrap_{kind}{'_side' if side else ''}"
                 f"{'' if inside is None else ('_inside' if inside else '_outside')}"] = {
                "instructions": ins, "count": n}
    X, A = setup.block_state
    profile = step_profile(setup, times)
    agree["composed_vs_fused_step"] = composed_step(setup, X, A)
    runs = {"vm": measure_runs(setup, repeat_runs, compiled=False)}
    if setup.compiled.get("available"):
        runs["compiled"] = measure_runs(setup, repeat_runs, compiled=True)
    traj = runs["vm"].pop("_traj")
    if "compiled" in runs:
        runs["compiled"].pop("_traj")
    # the one-at-a-time run and the integrator's run are the same steps
    n = len(stepped["q"])
    agree["stepped_vs_run_q"] = float(np.abs(stepped["q"] - traj.q[:n]).max())
    out = {"model": setup.name, "sizes": sizes, "setup": setup.times,
           "compiled": setup.compiled, "blocks_us": times, "agreement": agree,
           "expression_sizes": expr, "newton": newton, "runs": runs,
           "step_profile": profile, "notes": list(setup.notes)}
    out["step_summary_us"] = {
        "fused_vm": times["step_vm_us"], "fused_compiled": times.get("step_compiled_us"),
        "composed_vm": profile["composed_us"],
        "run_vm_per_step": runs["vm"]["median"]["per_step_us"],
        "run_compiled_per_step": runs.get("compiled", {}).get("median", {}).get("per_step_us"),
        "python_overhead_per_step_vm": runs["vm"]["median"]["python_overhead_per_step_us"],
        "ns_per_instruction_vm": 1e3 * times["step_vm_us"] / expr["step"]["instructions"]}
    if setup.mujoco is not None:
        out["mujoco"] = measure_mujoco(setup, setup.mujoco, times, repeat,
                                       runs["vm"]["median"],
                                       runs.get("compiled", {}).get("median"))
    elif peer is not None:
        out["mujoco"] = {"reference": peer, "note": "no MJCF twin: compared with myoFinger's "
                         "Euler step (a different model)",
                         "step_vm_ratio": times["step_vm_us"] / peer["euler_step_us"],
                         "step_compiled_ratio": None if "step_compiled_us" not in times
                         else times["step_compiled_us"] / peer["euler_step_us"]}
    out["load_average"] = [load0, load_average()]
    return out


def top_blocks(rec: dict, n: int = 3) -> dict:
    """The ``n`` largest blocks of the step, and the run's split."""
    prof = rec["step_profile"]
    shares, us = prof["shares"], prof["blocks_us"]
    top = sorted(shares.items(), key=lambda kv: -kv[1])[:n]
    return {"top_blocks": [{"block": k, "share": v, "us": us[k]} for k, v in top],
            "shares_sum": float(sum(shares.values())),
            "basis": "the step's pieces in the virtual machine, each timed alone times its "
                     "calls per step (the composed step)",
            "fused_over_composed": prof["fused_over_composed"],
            "run_vm_shares": rec["runs"]["vm"]["median"]["shares"]}


# ------------------------------------------------------------------------------------------
# the OCP's stage functions
# ------------------------------------------------------------------------------------------
def measure_ocp(label: str, problem, model, muscles, repeat: int) -> dict:
    """Stage functions and NLP evaluations of a problem in CasADi's virtual machine."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_stages

    problem = problem.replace(solver=dataclasses.replace(problem.solver, compile=False))
    t0 = T()
    oc = DMOCC(model, muscles, problem)
    build = T() - t0
    counts = bench_stages.counts(oc.tr)
    rng = np.random.default_rng(2026)
    rows, totals = [], {}
    for name, fn in oc.nlp.stage_functions.items():
        cnt = counts[name]
        t = bench_stages.vm_time(fn, cnt, repeat, rng)
        rows.append({"function": name, "instructions": int(fn.n_instructions()),
                     "count": cnt, "vm_ms": 1e3 * t, "vm_us_per_stage": 1e6 * t / max(cnt, 1)})
        k = bench_stages.kind(name)
        tot = totals.setdefault(k, {"instructions": 0, "vm_ms": 0.0})
        tot["instructions"] += int(fn.n_instructions()) * cnt
        tot["vm_ms"] += 1e3 * t
    t0 = T()
    try:
        guess = oc.initial_guess()
        x0, par = oc.start_point(*guess)
        start = "the problem's guess"
    except mf.errors.MuscleFingerError:
        x0 = np.clip(np.zeros(oc.nlp.nx), oc.lbx, oc.ubx)
        par = oc.start_point(*oc.initial_guess())[1]
        start = "zero clipped to the bounds"
    guess_s = T() - t0
    lam = np.random.default_rng(7).standard_normal(oc.nlp.ng)
    evals = {}
    for fname, fn, args in (("hess_lag", oc.nlp.hess_lag, [x0, par, 1.0, lam]),
                            ("jac_g", oc.nlp.jac_g, [x0, par]), ("g", oc.nlp.g, [x0, par]),
                            ("grad_f", oc.nlp.grad_f, [x0, par])):
        dargs = [ca.DM(a) for a in args]
        evals[f"{fname}_ms"] = 1e3 * per_call(lambda fn=fn, dargs=dargs: fn.call(dargs),
                                              max(3, repeat // 3))
    evals["iteration_estimate_ms"] = (evals["hess_lag_ms"] + evals["jac_g_ms"]
                                      + evals["grad_f_ms"] + 1.5 * evals["g_ms"])
    hess_rows = [r for r in rows if r["function"].endswith("_hess")]
    return {"problem": label, "nodes": problem.horizon.nodes, "nv": model.nv,
            "muscles": len(muscles) if muscles is not None else 0,
            "nx": oc.nlp.nx, "ng": oc.nlp.ng, "nnz_hess": oc.nlp.nnz_hess,
            "nnz_jac": oc.nlp.nnz_jac, "build_s": build, "guess_s": guess_s,
            "start_point": start, "stage_functions": rows, "per_nlp_evaluation": totals,
            "largest_hessian_stage": max(hess_rows, key=lambda r: r["vm_us_per_stage"])
            if hess_rows else None,
            "nlp_evaluations": evals}


def ocp_section(models: list[str], quick: bool, repeat: int) -> list[dict]:
    out = []
    if "finger" in models:
        problem = grasp_problem(nodes=11, dt_s=0.005) if quick else grasp_problem()
        model, muscles = load_problem_models(problem)
        out.append(measure_ocp("grasp" + ("_N11" if quick else ""), problem, model, muscles,
                               repeat))
    if "myohand" in models and myo_available():
        t0 = T()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem, model, muscles = load_checked_problem(PINCH)
        load = T() - t0
        rec = measure_ocp("myohand_pinch", problem, model, muscles, repeat)
        rec["load_s"] = load
        out.append(rec)
    return out


# ------------------------------------------------------------------------------------------
def versions() -> dict:
    import mujoco

    out = {"python": platform.python_version(), "numpy": np.__version__,
           "scipy": scipy.__version__, "casadi": ca.__version__, "pinocchio": md.version("pin"),
           "mujoco": mujoco.__version__, "musclefinger": mf.__version__}
    try:
        out["myo_sim"] = md.version("myo-sim")
    except md.PackageNotFoundError:
        out["myo_sim"] = None
    return out


def machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"machine": platform.machine(), "system": platform.system(), "cpu": cpu,
            "cpus": os.cpu_count()}


NOTES = [
    "Times are wall-clock medians on a shared machine; ratios to MuJoCo are medians of "
    "per-round ratios, ours and MuJoCo's timed in alternating rounds in this process.",
    "CasADi blocks are evaluated in place on numpy buffers (Function.buffer), as the "
    "integrator's chunks are; step_vm_python_call_us is one call from Python with "
    "conversion.",
    "Not isolated without changing the package, so timed as the smallest function "
    "containing them: the kinematics inside the DEL residual (lagrangian_gradient at the "
    "midpoint) and inside the tendon paths (muscle_lengths_next, the generalised force), "
    "the Hill curves inside muscle_newton, the tendon lengths and tensions inside the "
    "generalised force at q(n+1) (DiscreteMechanics.generalized_force, which the step's "
    "outputs contain).",
    "The step's pieces are VariationalStep._iteration_functions (del_newton, "
    "del_residual, muscle_lengths_next, muscle_newton), _finish and _node: the functions "
    "the fused step inlines. linear_solve in the profile is the step's own unrolled LU "
    "(CasADi); numpy and SciPy on the same Jacobian are in blocks_us.",
    "The run's Python overhead is its step wall time less the chunk calls, the fallbacks "
    "and the creation of the chunk maps (the instance's _chunk_fn and _redo wrapped to "
    "time them).",
    "MuJoCo: mj_step (Euler) of the same MJCF file at the experiment's step, from the "
    "reset state with the experiment's controls, 50 steps per sample; the tendon stage is "
    "mj_kinematics + mj_comPos + mj_tendon (lengths and Jacobians of all tendons); "
    "euler_step_own_timestep_us: 1000 steps at the file's own step.",
    "kinetic_energy_vs_pinocchio_j on myoHand: Pinocchio 4.1's computeKineticEnergy "
    "leaves out the armature of JointModelRevoluteUnaligned joints, the mirror includes "
    "it (musclefinger.symbolic, 'Known differences'); the mass matrices agree.",
    "index7 runs at h = 5e-5 s: with its flexors (144 N each) at A = 1 the run fails to "
    "converge at 4.5 ms with h = 1e-4 s.",
    "Compiled step functions: compiled here below --compile-limit SX instructions, else "
    "loaded only if the disk cache holds them (compiled.source); library_bytes is the size "
    "of the compiled library.",
]


def summary_row(rec: dict) -> dict:
    """The headline numbers of one model [us per step] and the ratios to MuJoCo."""
    s, mj = rec["step_summary_us"], rec.get("mujoco", {})
    peer = mj.get("euler_step_us") or (mj.get("reference") or {}).get("euler_step_us")
    row = {"nv": rec["sizes"]["nv"], "muscles": rec["sizes"]["muscles"],
           "wraps": rec["sizes"]["wraps"], "step_instructions":
           rec["expression_sizes"]["step"]["instructions"],
           "step_vm_us": s["fused_vm"], "step_compiled_us": s["fused_compiled"],
           "run_vm_per_step_us": s["run_vm_per_step"],
           "run_compiled_per_step_us": s["run_compiled_per_step"],
           "python_overhead_per_step_us": s["python_overhead_per_step_vm"],
           "fallback_steps": rec["runs"]["vm"]["median"]["fallback_steps"],
           "run_steps": rec["runs"]["vm"]["median"]["steps"],
           "mujoco_euler_step_us": peer,
           "mujoco_peer": "same model" if "euler_step_us" in mj else
           ("myofinger (reference)" if peer else None)}
    if "vs_step_vm" in mj:
        row["ratio_step_vm"] = mj["vs_step_vm"]["ratio"]
        row["ratio_step_compiled"] = mj.get("vs_step_compiled", {}).get("ratio")
    elif peer:
        row["ratio_step_vm"] = mj["step_vm_ratio"]
        row["ratio_step_compiled"] = mj["step_compiled_ratio"]
    if peer:
        row["ratio_run_vm"] = s["run_vm_per_step"] / peer
        row["ratio_run_compiled"] = (None if s["run_compiled_per_step"] is None
                                     else s["run_compiled_per_step"] / peer)
    row["time_to_first_step_s"] = rec["setup"].get("time_to_first_step", {}).get("total_s")
    return row


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", choices=MODELS, default=list(MODELS))
    ap.add_argument("--quick", action="store_true", help="a small run (seconds per model)")
    ap.add_argument("--repeat", type=int, default=None, help="timing samples per block")
    ap.add_argument("--no-ocp", action="store_true", help="leave the OCP section out")
    ap.add_argument("--compile-limit", type=int, default=COMPILE_LIMIT)
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    repeat = args.repeat or (5 if args.quick else 25)
    models = [m for m in args.models if m not in MJCF_MODELS or myo_available()]
    wall = T()
    out = {"benchmark": "hand_profile", "quick": args.quick, "repeat": repeat,
           "versions": versions(), "machine": machine(), "load_average_start": load_average(),
           "notes": NOTES, "summary": {}, "models": {}, "profile": {},
           "skipped": sorted(set(args.models) - set(models))}
    peer = reference_peer(repeat) if any(m not in MJCF_MODELS for m in models) else None
    for name in models:
        t0 = T()
        setup = prepare(name, quick=args.quick, compile_limit=args.compile_limit)
        rec = measure(setup, repeat=repeat, repeat_runs=2 if args.quick else 5,
                      newton_steps=10 if args.quick else 50, n_postures=4 if args.quick else 8,
                      peer=peer)
        rec["wall_s"] = T() - t0
        out["models"][name] = rec
        out["profile"][name] = top_blocks(rec)
        out["summary"][name] = summary_row(rec)
        print(f"{name}: {rec['wall_s']:.1f} s", file=sys.stderr)
    if not args.no_ocp:
        out["ocp"] = ocp_section(models, args.quick, max(3, repeat // 2))
    out["load_average_end"] = load_average()
    out["wall_s"] = T() - wall
    text = json.dumps(out, indent=2)
    print(text)
    if args.out is not None:
        atomic_write_json(args.out, out)
    return out


if __name__ == "__main__":
    main()
