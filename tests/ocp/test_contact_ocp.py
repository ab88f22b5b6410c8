"""Contact in the DMOCC: objects and contact pairs in problems and problem files, and a
muscle-driven push of a free ball solved and verified (the re-simulation with the same
contact law meets the optimum; the balance of the finger's angular momentum, the contact
moment included, holds)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from musclefinger.contact import ContactParameters, ContactPlane
from musclefinger.dynamics import balance
from musclefinger.errors import OCPError, ProblemFileError
from musclefinger.ocp import DMOCC, ContactHold, FramePathBounds, FrameTarget, Horizon
from musclefinger.ocp.dmocc import load_checked_problem, load_problem_models
from musclefinger.ocp.problem_file import dump_problem, load_problem, loads_problem

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "push_ball.toml"


def test_objects_and_contacts_round_trip_through_a_problem_file():
    problem = load_problem(EXAMPLE)
    assert [o.name for o in problem.objects] == ["ball"]
    (pair,) = problem.contacts
    assert pair.name == "pad/ball" and pair.parameters == ContactParameters.finger_pulp()
    assert problem.gravity_m_s2 == (0.0, 0.0, 0.0)
    plane = pair.__class__(pair.sphere, ContactPlane(None, (0, 0, -0.03), (0, 0.6, 0.8), "table"),
                           ContactParameters.finger_pulp(stiffness_pa=1e6))
    richer = problem.replace(contacts=(pair, plane), source=None)
    back = loads_problem(dump_problem(richer))
    assert back == richer


@pytest.mark.parametrize("table, field", [
    ("law = 'rubber'", "contact[0].law.preset"),
    ("law = { stiffness = 1.0 }", "contact[0].law.stiffness"),
    ("law = { stiffness_pa = 1e5, dissipation_s_per_m = 0.0 }",
     "contact[0].law.dissipation_s_per_m"),
    ("law = 'finger_pulp'\nplane_normal = [0, 0, 1]", "contact[0]"),
    ("law = 'finger_pulp'\nother_center_m = [0, 0]", "contact[0].other_center_m"),
    ("law = 'finger_pulp'", "contact[0]"),  # other_frame with neither radius nor plane
    ("law = 'finger_pulp'\nsphere_radius_m = -1.0", "contact[0].sphere_radius_m"),
])
def test_bad_contact_tables_name_their_field(table, field):
    text = EXAMPLE.read_text().replace('law = "finger_pulp"', table)
    if "sphere_radius_m = -1.0" in table:
        text = text.replace("sphere_radius_m = 0.006\n", "")
    if table == "law = 'finger_pulp'":
        text = text.replace("other_radius_m = 0.01\n", "")
    with pytest.raises(ProblemFileError) as err:
        loads_problem(text, EXAMPLE)
    assert err.value.field == field
    assert str(EXAMPLE) in str(err.value)


def test_bad_object_table_and_a_model_without_the_objects():
    text = EXAMPLE.read_text().replace('shape = "sphere"', 'shape = "cube"')
    with pytest.raises(ProblemFileError) as err:
        loads_problem(text, EXAMPLE)
    assert err.value.field == "object[0].shape"
    problem = load_problem(EXAMPLE)
    model, muscles = load_problem_models(problem.replace(objects=(), contacts=()))
    with pytest.raises(OCPError):
        DMOCC(model, muscles, problem)
    heavier = problem.replace(objects=(dataclasses.replace(problem.objects[0], mass_kg=0.1),))
    model, muscles = load_problem_models(heavier)
    with pytest.raises(OCPError) as err:  # a model with other objects than the problem's
        DMOCC(model, muscles, problem)
    assert err.value.field == "objects"
    with pytest.raises(OCPError):
        problem.replace(objects=problem.objects[0])  # one object, not a sequence


def test_path_bounds_from_a_time_on_hold_the_nodes_after_it(tmp_path):
    """``[[path]] from_s``: the box binds the nodes at or after ``from_s`` only (a hold
    phase), read from a problem file and written back; past the horizon it is refused."""
    problem = load_problem(EXAMPLE)
    c = problem.objects[0].position_m
    text = EXAMPLE.read_text() + (
        "\n[[path]]\nframe = \"ball\"\ncomponents = \"z\"\n"
        f"lower_m = [{c[2] - 0.003}]\nupper_m = [{c[2] + 0.001}]\nfrom_s = 0.0123\n")
    held = loads_problem(text, EXAMPLE)
    (path,) = [t for t in held.terms if isinstance(t, FramePathBounds)]
    assert path.from_s == 0.0123
    assert loads_problem(dump_problem(held.replace(source=None))) == held.replace(source=None)
    model, muscles = load_problem_models(held)
    tr = DMOCC(model, muscles, held.replace(horizon=Horizon(nodes=11, dt_s=0.002))).tr
    (block,) = [b for b in tr.blocks if b.name.startswith("path_")]
    assert (block.first, block.count) == (7, 4)  # nodes 7..10: t >= 0.0123 s at h = 2 ms
    with pytest.raises(OCPError) as err:
        DMOCC(model, muscles, held.replace(horizon=Horizon(nodes=6, dt_s=0.002)))
    assert err.value.field == "path[0].from_s"


def test_a_push_of_a_free_ball_with_a_contact_hold_solves_and_verifies():
    """The example on a short horizon (10 steps of 2 ms, the ball 0.5 mm down and 0.25 mm
    back) with a ``ContactHold`` from 10 ms on. IPOPT's optimum is re-simulated by the
    forward integrator with the same contact law to round-off and the ball ends in its
    target. At every step from ``from_s`` the pair's normal force at the step's midpoint
    (re-evaluated here with the contact set's own report) is at least the bound; the cone
    row is the friction's excess over the shrunk cone. The hold's table reads back, and an
    unknown pair is refused with a suggestion."""
    problem, model, muscles = load_checked_problem(EXAMPLE)
    c = np.array(problem.objects[0].position_m)
    target = FrameTarget.point("ball", (c[0] - 0.00025, c[2] - 0.0005), 0.0002, "xz")
    hold = ContactHold("pad/ball", from_s=0.01, min_normal_force_n=0.02)
    p = problem.replace(horizon=Horizon(nodes=11, dt_s=0.002), terms=(target, hold))
    solver = DMOCC(model, muscles, p)
    sol = solver.solve()
    s = sol.summary()
    assert sol.success, s["status"]
    assert s["verification_ok"] and s["resim_gap_m"] < 1e-9
    traj = sol.trajectory
    ball = traj.q[-1, -7:-4]
    assert abs(ball[0] - (c[0] - 0.00025)) <= 0.0002 + 1e-9
    assert abs(ball[2] - (c[2] - 0.0005)) <= 0.0002 + 1e-9
    assert s["contacts"]["pad/ball"]["peak_normal_force_n"] > 0.02
    assert s["object_displacement_m"]["ball"][2] == pytest.approx(ball[2] - c[2])
    assert balance(traj).momentum_max_rel < 1e-8
    sym, contacts, h = solver.sym, solver.tr.contacts, 0.002
    q = sol.trajectory.q
    qm = np.array([np.asarray(sym.interpolate(q[n], q[n + 1], 0.5)).ravel() for n in range(10)])
    v = np.array([np.asarray(sym.difference(q[n], q[n + 1])).ravel() / h for n in range(10)])
    rep = contacts.report(sym, qm, v)
    normal = rep["normal_force_n"][:, 0]
    assert np.all(normal[4:] >= 0.02 - 1e-8)  # steps 4..9 end at or after 0.01 s
    assert normal[:4].min() < 0.02  # before it the bound does not hold the push
    q0s, q1s = ca.SX.sym("q0", model.nq), ca.SX.sym("q1", model.nq)
    cone = ContactHold("pad/ball", friction_margin=0.25)
    fn = ca.Function("hold", [q0s, q1s], [solver.tr._hold_rows(cone, q0s, q1s, h)])
    got = np.asarray(fn(q[6], q[7])).ravel()
    friction = np.linalg.norm(rep["friction_force_n"][6, 0])
    mu = 0.75 * contacts.pairs[0].parameters.static_friction
    assert got[0] == pytest.approx(normal[6], rel=1e-12)
    assert got[1] == pytest.approx(friction**2 - (mu * normal[6]) ** 2, rel=1e-9)
    text = EXAMPLE.read_text() + ("\n[[hold]]\npair = \"pad/ball\"\nfrom_s = 0.01\n"
                                  "min_normal_force_n = 0.02\nfriction_margin = 0.1\n")
    held = loads_problem(text, EXAMPLE)
    assert held.terms_of(ContactHold) == (ContactHold("pad/ball", 0.01, 0.02, 0.1),)
    assert loads_problem(dump_problem(held.replace(source=None))) == held.replace(source=None)
    misspelt = loads_problem(text.replace('pair = "pad/ball"', 'pair = "pad/bal"'), EXAMPLE)
    with pytest.raises(OCPError) as err:
        DMOCC(model, muscles, misspelt)
    assert err.value.field == "hold[0].pair" and "pad/ball" in str(err.value)
