"""``musclefinger.viz.plots``: the muscle figure with and without excitations (its lines
and labels, not its pixels)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from musclefinger.dynamics.trajectory import Trajectory
from musclefinger.errors import ResultError
from musclefinger.viz import plots

NAMES = ("MFDP", "MFDS", "MED")


def trajectory(excitation: bool) -> Trajectory:
    n = 21
    t = np.linspace(0.0, 0.02, n)
    act = np.column_stack([0.01 + 0.9 * t / t[-1] * (k + 1) / 3 for k in range(3)])
    zeros, m = np.zeros(n), np.zeros((n, 3))
    exc = np.clip(act + 0.1, 0.0, 1.0) if excitation else None
    return Trajectory(model="finger", integrator="test", t_s=t, q=np.zeros((n, 5)),
                      v=np.zeros((n, 5)), activation=act, dl_cc_m=m, v_cc_m_s=m + 0.1,
                      l_mtc_m=m + 0.1, f_mtc_n=m + 1.0, kinetic_j=zeros, potential_j=zeros,
                      work_j=zeros, muscle_names=NAMES, excitation=exc)


@pytest.fixture
def figures(monkeypatch):
    """The figures plot_muscles makes, kept (and still written)."""
    kept = []
    save = plots._save

    def keep(fig, path):
        kept.append(fig)
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return kept


def lines(ax) -> dict[str, tuple[str, str, np.ndarray]]:
    return {ln.get_label(): (ln.get_color(), ln.get_linestyle(), np.asarray(ln.get_ydata()))
            for ln in ax.get_lines()}


def test_muscle_figure_without_excitations(figures, tmp_path):
    tr = trajectory(False)
    assert plots.plot_muscles(tr, tmp_path / "muscles.png").stat().st_size > 0
    ax = figures[0].axes[3]
    got = lines(ax)
    assert list(got) == list(NAMES)
    for k, name in enumerate(NAMES):
        np.testing.assert_array_equal(got[name][2], tr.activation[:, k])
        assert got[name][1] == "-"
    assert ax.get_ylabel() == "activation A [-]" and ax.get_legend() is None


def test_muscle_figure_draws_the_excitations_beside_the_activations(figures, tmp_path):
    tr = trajectory(True)
    plots.plot_muscles(tr, tmp_path / "muscles.png")
    ax = figures[0].axes[3]
    got = lines(ax)
    assert list(got) == [lab for n in NAMES for lab in (n, f"{n} excitation")]
    for k, name in enumerate(NAMES):
        color, style, y = got[f"{name} excitation"]
        np.testing.assert_array_equal(y, tr.excitation[:, k])
        np.testing.assert_array_equal(got[name][2], tr.activation[:, k])
        assert color == got[name][0] and style == "--"
    assert "excitation" in ax.get_ylabel()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(got)
    # the other panels are those of the trajectory without excitations
    plots.plot_muscles(dataclasses.replace(tr, excitation=None), tmp_path / "plain.png")
    for a, b in zip(figures[0].axes[:3], figures[1].axes[:3], strict=True):
        assert lines(a).keys() == lines(b).keys()


def test_muscle_figure_of_several_trajectories(figures, tmp_path):
    plots.plot_muscles({"optimal": trajectory(True), "guess": trajectory(False)},
                       tmp_path / "muscles.png")
    labels = list(lines(figures[0].axes[3]))
    assert "MFDP (optimal) excitation" in labels and "MFDP (guess)" in labels
    assert not any(lab.startswith("MFDP (guess) exc") for lab in labels)


def test_contact_figure_needs_contacts_and_draws_each_pair(tmp_path):
    traj = trajectory(False)
    with pytest.raises(ResultError):
        plots.plot_contacts(traj, tmp_path / "c.png")
    n = traj.t_s.size
    names = ("tip/ball", "ball/ground")
    rng = np.random.default_rng(5)
    with_contacts = dataclasses.replace(
        traj, contact_names=names, contact_normal_force_n=rng.random((n, 2)),
        contact_friction_force_n=rng.random((n, 2, 3)), contact_indentation_m=rng.random((n, 2)),
        contact_slip_speed_m_s=rng.random((n, 2)))
    out = plots.plot_contacts(with_contacts, tmp_path / "contacts.png")
    assert out.is_file() and out.stat().st_size > 1000
