"""The trajectory's field list, written once: resampling and saving keep every field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import musclefinger as mf
from musclefinger.dynamics.trajectory import NODE_FIELDS, TRAJECTORY_FIELDS, Trajectory
from musclefinger.errors import ParameterError


@pytest.fixture(scope="module")
def run(finger, finger_muscles):
    sched = mf.ActivationSchedule.constant([1.0, 1.0, 0.01], finger_muscles.hill)
    return mf.VariationalIntegrator(finger, finger_muscles, 1e-4, compile=False).run(sched, 0.005)


def test_every_array_field_is_listed(run):
    arrays = {f.name for f in dataclasses.fields(Trajectory)
              if isinstance(getattr(run, f.name), np.ndarray)}
    assert arrays <= set(TRAJECTORY_FIELDS)
    per_node = {name for name in arrays if getattr(run, name).shape[:1] == run.t_s.shape}
    assert per_node - {"residual"} == {n for n in NODE_FIELDS if getattr(run, n) is not None}


def test_subsample_takes_every_kth_node_of_every_field(run):
    sub = run.subsample(5)
    assert sub.t_s.size == run.t_s[::5].size and sub.dt_s == pytest.approx(5 * run.dt_s)
    for name in NODE_FIELDS:
        full = getattr(run, name)
        if full is None:
            assert getattr(sub, name) is None
        else:
            assert np.array_equal(getattr(sub, name), full[::5]), name
    assert sub.residual is None
    assert np.array_equal(run.take([0, 3]).q, run.q[[0, 3]])
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ParameterError):
            run.subsample(bad)


def test_save_and_load_keep_every_field(run, tmp_path):
    back = Trajectory.load(run.save(tmp_path / "trajectory.npz"))
    for name in TRAJECTORY_FIELDS:
        a, b = getattr(run, name), getattr(back, name)
        assert (a is None and b is None) or np.array_equal(a, b), name
