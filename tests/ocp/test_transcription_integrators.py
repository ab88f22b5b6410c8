"""The forward integrators a transcription hands out (for the guess and the re-simulations).

Checked against an independent truth: a :class:`VariationalIntegrator` built on its own
(its own discrete mechanics) runs the same controls to the same trajectory, bit for bit,
at the problem's step and ten times finer with the published curves. The transcription's
integrators share the discrete mechanics of the NLP where their curves are the same
(they do not depend on the step), and build one other for the other curves. Run with
and without the finger's passive joint properties (which the shared mechanics must carry),
in CasADi's virtual machine on both sides (``compile=False``: the same code path with and
without a C compiler, and nothing written to the cache).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import musclefinger as mf
from musclefinger.ocp.transcription import Transcription


@pytest.mark.parametrize("passive", [None, "finger"])
def test_integrators_share_the_mechanics_and_run_as_standalone_ones(passive):
    model = mf.load_model("finger")
    muscles = mf.load_muscles(model, "finger")
    if passive is not None:
        muscles = muscles.with_passive(mf.load_passive(model, passive))
    problem = mf.load_problem("grasp").replace(horizon=mf.Horizon(nodes=6, dt_s=1e-3))
    problem = replace(problem, solver=replace(problem.solver, compile=False))
    tr = Transcription(problem, model, muscles)
    smooth = problem.muscle.smooth
    same, fine = tr.integrator(1), tr.integrator(10, False)
    assert same.dm is tr.dm and same.smooth == smooth
    assert fine.dm is not tr.dm and fine.smooth is False
    assert tr.integrator(2).dm is tr.dm and tr.integrator(5, False).dm is fine.dm
    sched = mf.ActivationSchedule.constant([0.4, 0.6, 0.05], muscles.hill)
    for vi, k, curves in ((same, 1, smooth), (fine, 10, False)):
        alone = mf.VariationalIntegrator(model, muscles, 1e-3 / k, smooth=curves,
                                         muscle_rule=problem.muscle.rule, compile=False)
        a = vi.run(sched, 5e-3, q0=tr.q_start)
        b = alone.run(sched, 5e-3, q0=tr.q_start)
        assert a.q.shape == (5 * k + 1, model.nq)
        assert np.array_equal(a.q, b.q) and np.array_equal(a.dl_cc_m, b.dl_cc_m)
