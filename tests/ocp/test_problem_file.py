"""Problem files (musclefinger.ocp.problem_file): bundled files, round trips, bad input.

Every bundled file loads and dumps back to an equal problem; ``grasp.toml`` is the grasp's
short form; a problem built in Python with every kind of term round-trips exactly. Each
bad input is its own case: it raises :class:`ProblemFileError` (an ``OCPError``) whose
message names the file and the culprit (the field path and/or the value).
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace as dataclasses_replace
from pathlib import Path

import pytest

import musclefinger as mf
from musclefinger.errors import OCPError, ProblemFileError, UnknownNameError
from musclefinger.muscles import load_muscles
from musclefinger.ocp import problem_file as pf
from musclefinger.ocp.dmocc import DMOCC, load_checked_problem, load_problem_models
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.problem import (
    FinalConfiguration,
    FinalRest,
    FramePathBounds,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    MuscleOptions,
    Problem,
    SolverOptions,
    Start,
    TorqueActuator,
    TranscriptionOptions,
    check_against_model,
)
from musclefinger.ocp.problem_file import (
    bundled_problem_path,
    bundled_problems,
    dump_problem,
    load_problem,
    loads_problem,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[2]
BUNDLED = ("arm_lift", "cartpole_swingup", "double_pendulum_swingup", "grasp",
           "grasp_passive", "index7_flexion", "index7_flexion_slow", "index7_grasp_rest",
           "index7_reach_radial", "index7_reach_ulnar")


# --------------------------------------------------------------------------------------
# bundled files
# --------------------------------------------------------------------------------------
def test_bundled_names_and_paths():
    assert bundled_problems() == BUNDLED
    for name in BUNDLED:
        path = bundled_problem_path(name)
        assert path.is_file() and path.name == f"{name}.toml"
        assert bundled_problem_path(f"{name}.toml") == path


def test_unknown_bundled_name_suggests():
    with pytest.raises(UnknownNameError, match="did you mean 'grasp'"):
        bundled_problem_path("grsp")
    with pytest.raises(ProblemFileError, match="did you mean 'grasp'"):
        load_problem("grsp")


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_loads_and_round_trips(name):
    p = load_problem(name)
    assert p.source == str(bundled_problem_path(name))
    assert p.name == name
    text = dump_problem(p)
    assert loads_problem(text) == p.replace(source=None)
    # the dump is valid TOML on its own, and dumping again changes nothing
    tomllib.loads(text)
    assert dump_problem(loads_problem(text)) == text


def test_grasp_problem_is_the_grasp_file():
    """grasp_problem() states the grasp by the bundled file alone: without overrides it IS
    the file's problem."""
    p = load_problem("grasp")
    assert grasp_problem() == p
    # the table of activations by muscle name became the set's order (MFDP, MFDS, MED)
    assert p.guess.activation == (1.0, 1.0, 0.01)


def _grasp_changes(**overrides):
    """The fields of grasp_problem(**overrides) that differ from the file's (source aside)."""
    import dataclasses

    base, p = load_problem("grasp"), grasp_problem(**overrides)
    assert p.source is None  # no longer the file's problem
    return {f.name: getattr(p, f.name) for f in dataclasses.fields(p)
            if f.name != "source" and getattr(p, f.name) != getattr(base, f.name)}


@pytest.mark.parametrize("overrides, part, expected", [
    ({"nodes": 11}, "horizon", lambda b: Horizon(11, b.horizon.dt_s)),
    ({"dt_s": 1e-3}, "horizon", lambda b: Horizon(b.horizon.nodes, 1e-3)),
    ({"target_box_m": (0.06, 0.07, -0.05, -0.04)}, "terms",
     lambda b: (FrameTarget.box("fingertip", {"x": (0.06, 0.07), "z": (-0.05, -0.04)}),
                JointBounds("model"))),
    ({"rest_to_rest": True}, "terms",
     lambda b: (*b.terms_of(FrameTarget), FinalRest(), JointBounds("model"))),
    ({"joint_bounds": None}, "terms", lambda b: tuple(b.terms_of(FrameTarget))),
    ({"joint_bounds": {"pip": (0.0, 1.5)}}, "terms",
     lambda b: (*b.terms_of(FrameTarget), JointBounds(None, {"pip": (0.0, 1.5)}))),
    ({"objective": "activations"}, "objective", lambda b: {"activations": 1.0}),
    ({"objective": "stress"}, "objective", lambda b: {"stress": 1.0, "activations": 0.01}),
    ({"activation_regularization": 0.0}, "objective", lambda b: {"forces": 1.0}),
    ({"activation_regularization": 0.02}, "objective",
     lambda b: {"forces": 1.0, "activations": 0.02}),
    ({"smooth": False}, "muscle", lambda b: dataclasses_replace(b.muscle, smooth=False)),
    ({"activation_rate_limit": False}, "muscle",
     lambda b: dataclasses_replace(b.muscle, rate_limit=False)),
    ({"muscle_rule": "trapezoid"}, "muscle",
     lambda b: dataclasses_replace(b.muscle, rule="trapezoid")),
    ({"max_shortening": 1.5}, "muscle",
     lambda b: dataclasses_replace(b.muscle, max_shortening=1.5)),
    ({"guess": "previous/solution.npz"}, "guess",
     lambda b: Guess("previous/solution.npz", b.guess.activation, fit=False)),
    ({"guess_activation": (0.5, 0.5, 0.01)}, "guess",
     lambda b: Guess("forward", (0.5, 0.5, 0.01), fit=True)),
    ({"guess_fit": False}, "guess", lambda b: Guess("forward", b.guess.activation)),
    ({"passive": "finger"}, "passive", lambda b: "finger"),
    ({"momenta": True}, "transcription", lambda b: TranscriptionOptions(momenta=True)),
    ({"max_iter": 5}, "solver", lambda b: dataclasses_replace(b.solver, max_iter=5)),
    ({"tol": 1e-6}, "solver", lambda b: dataclasses_replace(b.solver, tol=1e-6)),
    ({"print_level": 5}, "solver", lambda b: dataclasses_replace(b.solver, print_level=5)),
    ({"hessian": "hybrid"}, "solver", lambda b: dataclasses_replace(b.solver, hessian="hybrid")),
    ({"objective_scaling": 1.0}, "solver",
     lambda b: dataclasses_replace(b.solver, objective_scaling=1.0)),
    ({"objective_scaling_target": 3.0}, "solver",
     lambda b: dataclasses_replace(b.solver, objective_scaling_target=3.0)),
    ({"compile": False}, "solver", lambda b: dataclasses_replace(b.solver, compile=False)),
    ({"ipopt_options": {"mu_strategy": "adaptive"}}, "solver",
     lambda b: dataclasses_replace(b.solver, ipopt={"mu_strategy": "adaptive"})),
])
def test_grasp_problem_override_changes_its_part_only(overrides, part, expected):
    assert _grasp_changes(**overrides) == {part: expected(load_problem("grasp"))}


def test_grasp_problem_overrides_cover_the_names():
    from musclefinger.ocp.grasp import GRASP_OVERRIDES

    with pytest.raises(OCPError, match="did you mean 'nodes'"):
        grasp_problem(node=11)
    assert set(GRASP_OVERRIDES) >= {"nodes", "dt_s", "target_box_m", "objective",
                                    "passive", "compile"}


def test_grasp_passive_file_is_the_grasp_with_passive_properties():
    """``grasp_passive.toml`` is the grasp with the finger's passive set, nothing else
    changed."""
    import dataclasses

    p = load_problem("grasp_passive")
    ref = grasp_problem(passive="finger")
    assert dataclasses.replace(p, source=None, name="grasp") == ref
    model, muscles = load_problem_models(p)
    assert muscles.passive is not None
    assert muscles.passive.as_tables() == mf.load_passive(model, "finger").as_tables()


def test_torque_driven_files_match_their_spec():
    cp = load_problem("cartpole_swingup")
    assert cp.model == "cartpole" and cp.muscles is None
    assert cp.torques == (TorqueActuator("slider", -20.0, 20.0),)
    assert (cp.horizon.nodes, cp.horizon.dt_s) == (201, 0.01)
    assert math.isclose(cp.horizon.duration_s, 2.0)
    assert cp.terms_of(FinalConfiguration)[0].configuration == (0.0, math.pi)
    assert cp.final_rest and cp.terms_of(JointBounds) == (JointBounds("model"),)
    assert cp.objective == {"torques": 1.0} and cp.guess.kind == "interpolate"
    dp = load_problem("double_pendulum_swingup")
    assert dp.torques == (TorqueActuator("shoulder", -20.0, 20.0),
                          TorqueActuator("elbow", -20.0, 20.0))
    assert (dp.horizon.nodes, dp.horizon.dt_s) == (101, 0.01)
    assert dp.terms_of(FinalConfiguration)[0].configuration == (math.pi, 0.0)
    assert dp.final_rest and dp.objective == {"torques": 1.0}


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_names_match_their_models(name):
    problem, model, muscles = load_checked_problem(name)
    check_against_model(problem, model, muscles)  # no error


@pytest.mark.slow  # compiles arm_lift's stage functions (test_bundled_problem_solves loads them)
def test_arm_lift_builds():
    problem, model, muscles = load_checked_problem("arm_lift")
    assert problem.model == "arm" and problem.muscles == "arm"
    assert problem.terms_of(FrameTarget)[0].frame == "arm_tip"
    dm = DMOCC(model, muscles, problem)
    assert dm.tr.N + 1 == problem.horizon.nodes


@pytest.mark.slow
@pytest.mark.parametrize("name", ["arm_lift", "cartpole_swingup", "double_pendulum_swingup"])
def test_bundled_problem_solves(name):
    """Each solves in a few seconds (the grasp, 40 s, is solved by the OCP tests)."""
    problem, model, muscles = load_checked_problem(name)
    sol = DMOCC(model, muscles, problem).solve()
    assert sol.status == "Solve_Succeeded" and sol.success
    if problem.terms_of(FrameTarget):
        assert sol.verification.in_target
    if problem.final_rest:
        assert sol.verification.final_momentum_max_rel < 1e-6


def test_package_data_ships_the_problem_files():
    with open(REPO / "pyproject.toml", "rb") as fh:
        data = tomllib.load(fh)["tool"]["setuptools"]["package-data"]["musclefinger.bundled"]
    assert "problems/*.toml" in data
    assert {p.stem for p in (REPO / "models" / "problems").glob("*.toml")} == set(BUNDLED)


# --------------------------------------------------------------------------------------
# round trips of problems built in Python
# --------------------------------------------------------------------------------------
def _everything() -> Problem:
    return Problem(
        model="models/my arm.urdf", muscles="my_muscles.toml",
        torques=(TorqueActuator("shoulder", (-1.0, -2.0, -3.0), (1.0, 2.0, 3.5)),
                 TorqueActuator("elbow", -0.25, 1e-3)),
        horizon=Horizon(17, 1.25e-3),
        start=Start((1.0, 0.0, 0.0, 0.0, 0.1), (0.0, 0.5, -0.5, 0.0)),
        terms=(FramePathBounds("tip", (-math.inf, -0.1), (0.3, math.inf), "xz"),
               JointBounds(None, {"elbow": (0.0, 2.5), "odd.name": (-1.0, 1.0)}),
               FrameTarget.box("tip", {"z": (0.1, 0.2), "x": (0.05, 0.05)}),
               FrameTarget.point("wrist", (0.1, 0.2, 0.3), 0.01),
               FrameTarget("elbow_frame", (0.25,), (0.25,), "y"),
               FinalConfiguration((0.0, 1.0, 0.0, 0.0, 0.1 + 0.2), 1e-6, ("shoulder",)),
               FinalRest()),
        objective={"forces": 0.5, "activations": 1e-2, "torques": 0.0},
        muscle=MuscleOptions(smooth=False, rate_limit=False, rule="trapezoid",
                             max_shortening=1.25),
        transcription=TranscriptionOptions(momenta=True),
        guess=Guess("previous/solution.npz", {"M1": 0.5}, (0.1, 0.2, 0.3, 0.4)),
        solver=SolverOptions(max_iter=7, tol=3e-7, print_level=5, hessian="hybrid",
                             hybrid_tol=2e-2, compile=False, solver="ipopt",
                             ipopt={"mu_strategy": "adaptive", "acceptable_iter": 4,
                                    "bound_push": 1e-8}),
        name='a "quoted" name \\ with ünïcode')


def test_everything_round_trips():
    p = _everything()
    text = dump_problem(p)
    assert loads_problem(text) == p
    assert dump_problem(loads_problem(text)) == text


@pytest.mark.parametrize("value", ["auto", True, False])
def test_momenta_choice_round_trips(value):
    p = _everything().replace(transcription=TranscriptionOptions(momenta=value))
    text = dump_problem(p)
    assert loads_problem(text).transcription.momenta == value
    assert loads_problem(text) == p


@pytest.mark.parametrize("fit", [True, False])
def test_guess_fit_round_trips(fit):
    p = grasp_problem(nodes=11)
    p = p.replace(guess=Guess("forward", (1.0, 1.0, 0.01), fit=fit))
    text = dump_problem(p)
    assert ("fit = true" in text) == fit
    assert loads_problem(text) == p and loads_problem(text).guess.fit is fit


def test_round_trip_keeps_source_and_list_activations(tmp_path):
    p = grasp_problem(nodes=11, rest_to_rest=True, joint_bounds={"pip": (0.0, 1.5)},
                      guess_activation=(0.3, 0.2, 0.1), compile=True)
    path = pf.save_problem(p, tmp_path / "g.toml")
    q = load_problem(path)
    assert q.source == str(path) and q.replace(source=None) == p
    assert "MFDP, MFDS, MED" in path.read_text()  # the list's order, as a comment


def test_term_order_is_canonical():
    a = Problem(muscles="finger", terms=(JointBounds(), FrameTarget.point("fingertip", (0, 0, 0))))
    b = Problem(muscles="finger", terms=(FrameTarget.point("fingertip", (0, 0, 0)), JointBounds()))
    assert a == b and isinstance(a.terms[0], FrameTarget)


def test_relative_paths_resolve_against_the_file(tmp_path):
    src = REPO / "models" / "urdf"
    (tmp_path / "sub").mkdir()
    for name in ("finger.urdf", "finger_muscles.toml"):
        (tmp_path / "sub" / name).write_text((src / name).read_text())
    path = tmp_path / "sub" / "p.toml"
    text = BASE.replace('name = "finger"\nmuscles = "finger"',
                        'name = "finger.urdf"\nmuscles = "finger_muscles.toml"')
    path.write_text(text)
    p = load_problem(path)
    # the activation table was checked against the file beside the problem
    assert p.guess.activation == (1.0, 1.0, 0.01)
    model, muscles = load_problem_models(p)
    assert muscles.names == ("MFDP", "MFDS", "MED") and model.nq > 0


def test_partial_activation_table_stays_a_table():
    p = loads_problem(BASE.replace("activation = { MFDP = 1.0, MFDS = 1.0, MED = 0.01 }",
                                   "activation = { MED = 0.5 }"))
    assert p.guess.activation == {"MED": 0.5}


def test_defaults_of_optional_tables():
    text = "\n".join(line for line in BASE.splitlines() if not line.startswith("[problem]")
                     and not line.startswith('name = "t"'))
    p = loads_problem(text, source="some/where/mine.toml")
    assert p.name == "mine" and p.source == "some/where/mine.toml"
    assert p.muscle == MuscleOptions()
    assert p.transcription == TranscriptionOptions() and p.transcription.momenta == "auto"
    assert not p.transcription.uses_momenta(p.horizon.nodes)  # 11 nodes: positions only


# --------------------------------------------------------------------------------------
# bad input, each its own case
# --------------------------------------------------------------------------------------
BASE = """\
[problem]
name = "t"

[model]
name = "finger"
muscles = "finger"

[horizon]
nodes = 11
dt_s = 0.0005

[[target]]
frame = "fingertip"
box_m = { x = [0.070, 0.076], z = [-0.046, -0.040] }

[objective]
forces = 1.0

[guess]
kind = "forward"
activation = { MFDP = 1.0, MFDS = 1.0, MED = 0.01 }

[solver]
hessian = "exact"
compile = false
"""
BOX = "box_m = { x = [0.070, 0.076], z = [-0.046, -0.040] }"
ACT = "activation = { MFDP = 1.0, MFDS = 1.0, MED = 0.01 }"


def sub(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new)


def add(text: str) -> str:
    return BASE + "\n" + text + "\n"


BAD = [
    pytest.param(sub('muscles = "finger"', 'muscles = "finger"\npassive = 3'),
                 ["model.passive", "3"], id="passive-not-a-string"),
    pytest.param(sub('muscles = "finger"', 'passive = "finger"'),
                 ["model.passive", "muscle set"], id="passive-without-muscles"),
    pytest.param(sub('muscles = "finger"', 'muscles = "finger"\npasive = "finger"'),
                 ["model.pasive", "did you mean 'passive'"], id="passive-misspelt"),
    # unknown tables and keys, with suggestions
    pytest.param(add("[solvr]\nx = 1"), ["solvr", "did you mean 'solver'"], id="unknown-table"),
    pytest.param(add("[torques]\njoint = 'x'"), ["torques", "did you mean 'torque'"],
                 id="unknown-table-plural"),
    pytest.param(sub("nodes = 11", "nodes = 11\nnode = 3"),
                 ["horizon.node", "did you mean 'nodes'"], id="unknown-key"),
    pytest.param(sub(BOX, BOX + "\ntolerance_mm = 0.001"),
                 ["target[0].tolerance_mm", "did you mean 'tolerance_m'"],
                 id="unknown-key-in-array"),
    pytest.param(sub('hessian = "exact"', 'hessian = "exact"\nmax_iters = 3'),
                 ["solver.max_iters", "did you mean 'max_iter'"], id="unknown-solver-key"),
    pytest.param(sub("[horizon]\nnodes = 11\ndt_s = 0.0005\n", ""), ["missing table [horizon]"],
                 id="missing-horizon"),
    pytest.param(sub("dt_s = 0.0005", "dt = 0.0005"), ["horizon.dt", "did you mean 'dt_s'"],
                 id="dt-without-unit"),
    pytest.param(sub('name = "finger"\n', ""), ["model.name", "missing"], id="missing-model-name"),
    pytest.param(sub("[objective]\nforces = 1.0\n", ""), ["missing table [objective]"],
                 id="missing-objective"),
    # wrong types
    pytest.param(sub("nodes = 11", 'nodes = "11"'), ["horizon.nodes", "'11'", "integer"],
                 id="string-for-nodes"),
    pytest.param(sub("nodes = 11", "nodes = 11.0"), ["horizon.nodes", "11.0"],
                 id="float-for-nodes"),
    pytest.param(sub("dt_s = 0.0005", "dt_s = [0.0005]"), ["horizon.dt_s", "[0.0005]"],
                 id="list-for-dt"),
    pytest.param(sub("dt_s = 0.0005", "dt_s = true"), ["horizon.dt_s", "True"],
                 id="bool-for-dt"),
    pytest.param(sub("nodes = 11", "nodes = false"), ["horizon.nodes", "False"],
                 id="bool-for-nodes"),
    pytest.param(sub("dt_s = 0.0005", 'dt_s = "None"'), ["horizon.dt_s", "'None'"],
                 id="none-like-dt"),
    pytest.param(sub("dt_s = 0.0005", "dt_s = 1979-05-27"), ["horizon.dt_s", "1979"],
                 id="date-for-dt"),
    pytest.param(sub('name = "finger"', "name = 3"), ["model.name", "3"], id="number-for-model"),
    pytest.param(sub('name = "finger"', 'name = ""'), ["model.name", "''"], id="empty-model"),
    pytest.param(sub('muscles = "finger"', "muscles = ['finger']"), ["model.muscles", "['finger']"],
                 id="list-for-muscles"),
    pytest.param(sub(ACT, 'activation = { MFDP = "full", MFDS = 1.0, MED = 0.01 }'),
                 ["guess.activation.MFDP", "'full'"], id="string-activation"),
    pytest.param(sub(ACT, ACT + '\ntorque = "none"'), ["guess.torque", "'none'"],
                 id="string-for-guess-torque"),
    pytest.param(sub('name = "t"', "name = 7"), ["problem.name", "7"], id="number-for-name"),
    pytest.param("objective = 1.0\n" + sub("[objective]\nforces = 1.0\n", ""),
                 ["field: objective;", "must be a table"],
                 id="objective-not-a-table"),
    pytest.param(add("[[start]]\nconfiguration = [0.0]"), ["start", "table"],
                 id="start-as-array"),
    pytest.param(add("[torque]\njoint = 'pip'\nlower = -1.0\nupper = 1.0"),
                 ["torque", "[[torque]]"], id="torque-not-an-array"),
    pytest.param(sub("[solver]\n", "[muscle]\nsmooth = \"yes\"\n\n[solver]\n"),
                 ["muscle.smooth", "'yes'"], id="string-for-bool"),
    pytest.param(add("[final]\nrest = 1"), ["final.rest", "1"], id="number-for-rest"),
    pytest.param(sub(BOX, 'box_m = { x = "0.07", z = [-0.046, -0.040] }'),
                 ["target[0].box_m.x", "'0.07'"], id="string-for-box-axis"),
    # ranges
    pytest.param(sub("dt_s = 0.0005", "dt_s = -0.001"), ["horizon.dt_s", "-0.001", "positive"],
                 id="negative-dt"),
    pytest.param(sub("dt_s = 0.0005", "dt_s = 0.0"), ["horizon.dt_s", "0.0", "positive"],
                 id="zero-dt"),
    pytest.param(sub("nodes = 11", "nodes = 2"), ["horizon.nodes", "2", "at least 3"],
                 id="two-nodes"),
    pytest.param(sub("dt_s = 0.0005", "dt_s = nan"), ["horizon.dt_s", "finite"], id="nan-dt"),
    pytest.param(sub("dt_s = 0.0005", "dt_s = inf"), ["horizon.dt_s", "inf"], id="inf-dt"),
    pytest.param(add("[start]\nvelocity = [0.0, -inf, 0.0]"), ["start.velocity[1]", "finite"],
                 id="inf-in-start"),
    pytest.param(sub('hessian = "exact"', 'hessian = "exact"\nmax_iter = -1'),
                 ["solver.max_iter", "-1"], id="negative-max-iter"),
    pytest.param(sub('hessian = "exact"', 'hessian = "exact"\nprint_level = 13'),
                 ["solver.print_level", "13"], id="print-level-too-high"),
    # targets and bounds
    pytest.param(sub(BOX, "box_m = { x = [0.076, 0.070], z = [-0.046, -0.040] }"),
                 ["target[0].box_m.x", "empty", "[0.076, 0.07]"], id="inverted-box"),
    pytest.param(sub(BOX, "box_m = { x = [0.070, 0.070], z = [-0.046, -0.040] }"),
                 ["target[0].box_m.x", "empty"], id="empty-box"),
    pytest.param(sub(BOX, "box_m = {}"), ["target[0].box_m", "at least one axis"],
                 id="box-without-axes"),
    pytest.param(sub(BOX, "box_m = { x = [0.070, 0.076], w = [0.0, 1.0] }"),
                 ["target[0].box_m.w", "x, y, z"], id="box-unknown-axis"),
    pytest.param(sub(BOX, "box_m = { x = [0.070, 0.076, 0.08] }"),
                 ["target[0].box_m.x", "2"], id="box-axis-three-numbers"),
    pytest.param(sub(BOX, BOX + "\npoint_m = [0.07, 0.0, -0.04]"),
                 ["target[0]", "not both"], id="box-and-point"),
    pytest.param(sub(BOX, ""), ["target[0]", "either box_m or point_m"],
                 id="neither-box-nor-point"),
    pytest.param(sub(BOX, 'point_m = [0.07, -0.04]\ncomponents = "xq"'),
                 ["target[0].components", "'xq'"], id="point-unknown-component"),
    pytest.param(sub(BOX, 'point_m = [0.07, -0.04, 0.0]\ncomponents = "xz"'),
                 ["target[0].point_m", "2"], id="point-wrong-length"),
    pytest.param(sub(BOX, "point_m = [0.07, 0.0, -0.04]\ntolerance_m = -0.001"),
                 ["target[0].tolerance_m", "-0.001"], id="negative-tolerance"),
    pytest.param(sub(BOX, BOX + "\ncomponents = 'xz'"), ["target[0].components", "point"],
                 id="components-with-box"),
    pytest.param(add("[[path]]\nframe = 'fingertip'\ncomponents = 'z'\nlower_m = [0.1]\n"
                     "upper_m = [-0.1]"), ["path[0].lower_m/upper_m[0]", "empty"],
                 id="inverted-path-bounds"),
    pytest.param(add("[joint_bounds]\nranges = { pip = [1.0, 0.0] }"),
                 ["joint_bounds.ranges.pip", "(1.0, 0.0)"], id="inverted-joint-range"),
    pytest.param(add("[joint_bounds]\nsource = 'urdf'"), ["joint_bounds.source", "'urdf'"],
                 id="joint-bounds-source"),
    pytest.param(add("[[torque]]\njoint = 'pip'\nlower = 1.0\nupper = -1.0"),
                 ["torque[0].lower/upper[0]", "(1.0, -1.0)"], id="inverted-torque-bounds"),
    pytest.param(add("[[torque]]\njoint = 'pip'\nlower = -1.0\nupper = 1.0\n"
                     "[[torque]]\njoint = 'pip'\nlower = -2.0\nupper = 2.0"),
                 ["torque", "two actuators", "'pip'"], id="two-actuators-one-joint"),
    pytest.param(add("[[torque]]\njoint = 'pip'\nupper = 1.0"), ["torque[0].lower", "missing"],
                 id="torque-without-lower"),
    pytest.param(add("[final]\ntolerance = 0.1"), ["final.tolerance", "configuration"],
                 id="tolerance-without-configuration"),
    # objective
    pytest.param(sub("forces = 1.0", "forcse = 1.0"),
                 ["objective.forcse", "did you mean 'forces'"], id="unknown-objective"),
    pytest.param(sub("forces = 1.0", "forces = -1.0"), ["objective.forces", "-1.0"],
                 id="negative-weight"),
    pytest.param(sub("forces = 1.0", "forces = 0.0\nactivations = 0"),
                 ["objective", "every weight is zero"], id="all-weights-zero"),
    pytest.param(sub("forces = 1.0", 'forces = "high"'), ["objective.forces", "'high'"],
                 id="string-weight"),
    # solver
    pytest.param(add("[solver.ipopt]\nmu_stratgy = 'adaptive'"),
                 ["solver.ipopt.mu_stratgy", "did you mean 'mu_strategy'"], id="ipopt-misspelt"),
    pytest.param(add("[solver.ipopt]\nmax_cpu_time = 'long'"),
                 ["solver.ipopt.max_cpu_time", "'long'"], id="ipopt-wrong-type"),
    pytest.param(add("[solver.ipopt]\nacceptable_iter = 1.5"),
                 ["solver.ipopt.acceptable_iter", "1.5"], id="ipopt-float-for-int"),
    pytest.param(add("[solver.ipopt]\nmu_strategy = 1"), ["solver.ipopt.mu_strategy", "1"],
                 id="ipopt-number-for-string"),
    pytest.param(sub("compile = false", 'compile = "no"'), ["solver.compile", "'no'"],
                 id="compile-no"),
    pytest.param(sub('hessian = "exact"', 'hessian = "exct"'),
                 ["solver.hessian", "did you mean 'exact'"], id="hessian-exct"),
    pytest.param(sub('hessian = "exact"', 'hessian = "exact"\nsolver = "ipop"'),
                 ["solver.solver", "did you mean 'ipopt'"], id="solver-misspelt"),
    # muscles, guess, actuators
    pytest.param(sub(ACT, "activation = { MFDPP = 1.0, MFDS = 1.0, MED = 0.01 }"),
                 ["guess.activation.MFDPP", "did you mean 'MFDP'"], id="unknown-muscle"),
    pytest.param(sub(ACT, "activation = { MFDP = 1.5, MFDS = 1.0, MED = 0.01 }"),
                 ["guess.activation.MFDP", "1.5"], id="activation-above-one"),
    pytest.param(sub(ACT, "activation = [1.0, -0.1, 0.01]"), ["guess.activation", "-0.1"],
                 id="activation-below-zero"),
    pytest.param(sub('kind = "forward"', 'kind = "forwrd"'),
                 ["guess.kind", "did you mean 'forward'"], id="guess-kind-misspelt"),
    pytest.param(sub("[solver]\n", '[muscle]\nrule = "trapezoidal"\n\n[solver]\n'),
                 ["muscle.rule", "did you mean 'trapezoid'"], id="rule-misspelt"),
    pytest.param(sub("[solver]\n", "[muscle]\nmax_shortening = 0.9\n\n[solver]\n"),
                 ["muscle.max_shortening", "0.9", ">= 1"], id="max-shortening-below-one"),
    pytest.param(sub("[solver]\n", '[muscle]\nmax_shortening = "fast"\n\n[solver]\n'),
                 ["muscle.max_shortening", "fast"], id="max-shortening-string"),
    pytest.param(add('[transcription]\nmomenta = "yes"'),
                 ["transcription.momenta", "'yes'", "true, false or 'auto'"], id="momenta-string"),
    pytest.param(add('[transcription]\nmomenta = "atuo"'),
                 ["transcription.momenta", "did you mean 'auto'"], id="momenta-auto-misspelt"),
    pytest.param(add("[transcription]\nmomenta = 1"),
                 ["transcription.momenta", "value: 1", "true, false or 'auto'"],
                 id="momenta-number"),
    pytest.param(sub(ACT, ACT + '\nfit = "yes"'),
                 ["guess.fit", "'yes'", "true or false"], id="guess-fit-string"),
    pytest.param(sub(ACT, ACT + "\nfit = 1"),
                 ["guess.fit", "value: 1", "true or false"], id="guess-fit-number"),
    pytest.param(sub('kind = "forward"', 'kind = "interpolate"').replace(ACT, ACT + "\nfit = true"),
                 ["guess.fit", "'interpolate'", "forward"], id="guess-fit-not-forward"),
    pytest.param(sub(ACT, ACT + "\nfitted = true"),
                 ["guess.fitted", "did you mean 'fit'"], id="guess-fit-misspelt"),
    pytest.param(add("[transcription]\nmomentum = true"),
                 ["transcription.momentum", "did you mean 'momenta'"], id="momenta-misspelt"),
    pytest.param(sub('muscles = "finger"\n', "").replace(ACT + "\n", ""),
                 ["no actuators", "muscles/torques"], id="no-actuators"),
    # the text itself
    pytest.param(sub("nodes = 11", "nodes = = 11"), ["malformed TOML", "line 9"],
                 id="toml-syntax-error"),
    pytest.param(sub(BOX, "box_m = { x = [0.070, 0.076], z = [-0.046, -0.040]"),
                 ["malformed TOML", "line 14"], id="toml-unclosed-table"),
    pytest.param(add("[horizon]\nnodes = 12"), ["malformed TOML", "line"],
                 id="toml-table-twice"),
    pytest.param(add("x = " + "[" * 40 + "]" * 40).replace("\nx = ", "\n[start]\nx = "),
                 ["nested too deeply", "depth 40"], id="deep-nesting"),
]


def _assert_names(exc: Exception, path: Path, fragments: list[str]) -> None:
    """The message names the file and every fragment (field path, value, suggestion)."""
    msg = str(exc)
    assert str(path) in msg, msg
    for fragment in fragments:
        assert fragment in msg, (fragment, msg)


@pytest.mark.parametrize(("text", "fragments"), BAD)
def test_bad_problem_file(tmp_path, text, fragments):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ProblemFileError) as info:
        load_problem(path)
    assert isinstance(info.value, OCPError)
    _assert_names(info.value, path, fragments)


@pytest.mark.parametrize(("text", "fragments"), BAD[:3])
def test_bad_text_without_a_file(text, fragments):
    with pytest.raises(ProblemFileError) as info:
        loads_problem(text)
    assert info.value.file is None and all(f in str(info.value) for f in fragments)


@pytest.fixture(scope="module")
def finger():
    model = mf.load_model("finger")
    return model, load_muscles(model, "finger")


MODEL_BAD = [
    pytest.param(add("[[torque]]\njoint = 'slider'\nlower = -1.0\nupper = 1.0"),
                 ["torque[0].joint", "'slider'"], id="torque-on-missing-joint"),
    pytest.param(sub('frame = "fingertip"', 'frame = "fingertop"'),
                 ["target[0].frame", "'fingertop'", "did you mean 'fingertip'"],
                 id="unknown-frame"),
    pytest.param(add("[[path]]\nframe = 'nail'\ncomponents = 'z'\nlower_m = [-1.0]\n"
                     "upper_m = [1.0]"), ["path[0].frame", "'nail'"], id="unknown-path-frame"),
    pytest.param(add("[final]\nconfiguration = [0.0, 0.0]"),
                 ["final.configuration", "nq"], id="final-configuration-wrong-length"),
    pytest.param(add("[start]\nvelocity = [0.0]"), ["start.velocity", "nv"],
                 id="start-velocity-wrong-length"),
    pytest.param(add("[joint_bounds]\nranges = { pipp = [0.0, 1.0] }"),
                 ["joint_bounds.ranges", "'pipp'", "did you mean 'pip'"],
                 id="joint-range-unknown-joint"),
    pytest.param(sub(ACT, "activation = [1.0, 1.0]"), ["guess.activation", "3 muscles"],
                 id="activation-list-wrong-length"),
]


@pytest.mark.parametrize(("text", "fragments"), MODEL_BAD)
def test_bad_against_the_model(tmp_path, finger, text, fragments):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    problem = load_problem(path)  # well-formed: the names are checked with the model
    with pytest.raises(OCPError) as info:
        check_against_model(problem, *finger)
    _assert_names(info.value, path, fragments)


def test_passive_entry_sets_the_muscles_passive_properties(tmp_path):
    """``[model] passive`` attaches the named passive set (the same tables as
    :func:`musclefinger.load_passive` reads), ``"none"`` removes a muscle file's own, and
    the entry round-trips through the dump."""
    path = tmp_path / "p.toml"
    path.write_text(sub('muscles = "finger"', 'muscles = "finger"\npassive = "finger"'))
    problem = load_problem(path)
    assert problem.passive == "finger"
    assert loads_problem(dump_problem(problem)).passive == "finger"
    model, muscles = load_problem_models(problem)
    ref = mf.load_passive(model, "finger")
    assert muscles.passive is not None
    assert muscles.passive.as_tables() == ref.as_tables()
    oc = DMOCC(model, load_muscles(model, "finger"), problem)  # DMOCC applies it too
    assert oc.muscles.passive is not None
    assert load_problem_models(grasp_problem(nodes=11))[1].passive is None
    index7 = Problem(model="index7", muscles="index7", passive="none",
                     horizon=Horizon(11, 5e-4), terms=(FinalRest(),),
                     objective={"activations": 1.0})
    assert load_problem_models(index7)[1].passive is None
    assert load_problem_models(replace_passive(index7, None))[1].passive is not None


def replace_passive(problem, value):
    import dataclasses

    return dataclasses.replace(problem, passive=value)


def test_missing_passive_file_names_it(tmp_path):
    from musclefinger.errors import MuscleFingerError

    problem = Problem(model="finger", muscles="finger", passive=str(tmp_path / "no.toml"),
                      horizon=Horizon(11, 5e-4), terms=(FinalRest(),),
                      objective={"forces": 1.0})
    with pytest.raises(MuscleFingerError, match="no.toml"):
        load_problem_models(problem)


def test_load_checked_problem_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(sub('frame = "fingertip"', 'frame = "fingertop"'))
    with pytest.raises(ProblemFileError, match="target\\[0\\].frame"):
        load_checked_problem(path)


def test_unknown_muscle_in_activation_when_the_set_is_not_found(tmp_path, finger):
    """Without the muscle file at hand the table is kept, and the model check catches it."""
    text = sub('muscles = "finger"', 'muscles = "elsewhere.toml"').replace(
        "MFDP = 1.0", "MFDPP = 1.0")
    problem = loads_problem(text)
    assert problem.guess.activation == {"MFDPP": 1.0, "MFDS": 1.0, "MED": 0.01}
    with pytest.raises(OCPError, match="MFDPP.*did you mean 'MFDP'"):
        check_against_model(problem, *finger)


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(BASE.replace('name = "t"', 'name = "Müller"').encode("latin-1"))
    with pytest.raises(ProblemFileError, match="not UTF-8.*line 2") as info:
        load_problem(path)
    assert str(path) in str(info.value)


def test_utf8_with_bom_is_read(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    assert load_problem(path).name == "t"


def test_huge_file_refused_before_reading(tmp_path):
    path = tmp_path / "huge.toml"
    path.write_text(BASE + "# " + "x" * 2_000_000 + "\n")
    with pytest.raises(ProblemFileError, match="too large") as info:
        load_problem(path)
    assert str(path) in str(info.value) and "bytes" in str(info.value)
    with pytest.raises(ProblemFileError, match="too large"):
        loads_problem(path.read_text())


def test_missing_file(tmp_path):
    path = tmp_path / "nothing.toml"
    with pytest.raises(ProblemFileError, match="not found") as info:
        load_problem(path)
    assert str(path) in str(info.value)
    with pytest.raises(ProblemFileError, match="by its name, 'grasp'"):
        load_problem(tmp_path / "grasp.toml")


def test_directory_instead_of_a_file(tmp_path):
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(ProblemFileError, match="is a folder") as info:
        load_problem(folder)
    assert str(folder) in str(info.value)


def test_syntax_error_has_line_and_column(tmp_path):
    path = tmp_path / "syntax.toml"
    path.write_text(sub("nodes = 11", "nodes = = 11"))
    with pytest.raises(ProblemFileError) as info:
        load_problem(path)
    assert info.value.element == "line 9, column 9"


def test_nesting_ignores_brackets_in_strings_and_comments():
    deep = "[" * 40
    text = BASE.replace('name = "t"', f'name = "{deep}" # {deep}') + f"\n# '''{deep}'''\n"
    assert loads_problem(text).name == deep


def test_not_text():
    with pytest.raises(ProblemFileError, match="must be a string"):
        loads_problem(3)
    with pytest.raises(ProblemFileError, match="writes a Problem"):
        dump_problem({"problem": {"name": "grasp"}})  # the data, not a Problem
