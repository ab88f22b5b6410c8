"""Figures of the paper's kinds from trajectories (matplotlib's object-oriented API).

* :func:`plot_muscles`: l_MTC, F_MTC, v_CC and A of each muscle over time (Fig. 3, 7, 9),
  with each muscle's excitation beside its activation where the trajectory has them;
* :func:`plot_fingertip`: the fingertip path in the x-z plane, with the logarithmic
  spirals and the target box of an optimal control problem (Fig. 6 left, Fig. 8);
* :func:`plot_balance`: energy and angular momentum, absolute and their per-step balance
  errors, for one or several integrators side by side (Fig. 4, Fig. 6 right);
* :func:`plot_joints`: joint coordinates and actuator torques over time;
* :func:`plot_contacts`: each contact pair's normal and friction forces, indentation and
  slip speed over time.

Every function writes a PNG atomically and returns its path; nothing is shown on screen.
Figures are made with :class:`matplotlib.figure.Figure` and rendered by the Agg canvas
directly, so importing this module selects no backend and changes no global state.
Units are SI on the axes except lengths in mm where the paper uses mm.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from ..dynamics.balance import balance
from ..dynamics.trajectory import Trajectory
from ..errors import ResultError
from ..fileio import atomic_write_bytes

__all__ = ["plot_muscles", "plot_fingertip", "plot_balance", "plot_joints", "plot_contacts"]

_COLORS = ("tab:green", "tab:red", "tab:blue", "tab:orange", "tab:purple", "tab:brown")


def _save(fig, path: Path) -> Path:
    # the whole figure, not cropped to its drawn content (bbox_inches="tight"), which
    # draws it twice: a third of the time of a figure
    buf = io.BytesIO()
    FigureCanvasAgg(fig)
    fig.savefig(buf, format="png", dpi=110)
    return atomic_write_bytes(Path(path), buf.getvalue())


def _subplots(nrows: int = 1, ncols: int = 1, **kw):
    fig = Figure(figsize=kw.pop("figsize", (8, 6)))
    return fig, fig.subplots(nrows, ncols, **kw)


def plot_muscles(traj: Trajectory | Mapping[str, Trajectory], path: Path,
                 title: str = "") -> Path:
    """l_MTC [mm], F_MTC [N], v_CC [m/s] and activation of every muscle over time.

    Several trajectories (a mapping label -> trajectory) are drawn with different line
    styles, e.g. integrators side by side. A trajectory with excitations
    (``Trajectory.excitation``) has each muscle's excitation drawn beside its activation,
    in the muscle's colour, dashed (thinner), labelled ``<muscle> excitation``; the
    activation panel then has a legend of its own.
    """
    trajs = traj if isinstance(traj, Mapping) else {traj.integrator: traj}
    fig, axes = _subplots(2, 2, figsize=(10, 7), sharex=True)
    styles = ("-", "--", ":", "-.")
    for s, (label, tr) in enumerate(trajs.items()):
        for k, name in enumerate(tr.muscle_names):
            c = _COLORS[k % len(_COLORS)]
            lab = f"{name} ({label})" if len(trajs) > 1 else name
            kw = dict(color=c, ls=styles[s % len(styles)], lw=1.4, label=lab)
            axes[0, 0].plot(tr.t_s, 1e3 * tr.l_mtc_m[:, k], **kw)
            axes[0, 1].plot(tr.t_s, tr.f_mtc_n[:, k], **kw)
            axes[1, 0].plot(tr.t_s, tr.v_cc_m_s[:, k], **kw)
            axes[1, 1].plot(tr.t_s, tr.activation[:, k], **kw)
            if tr.excitation is not None:
                axes[1, 1].plot(tr.t_s, tr.excitation[:, k], color=c, ls="--", lw=1.0,
                                label=f"{lab} excitation")
    for ax, lab in zip(axes.flat, ("$l_{MTC}$ [mm]", "$F_{MTC}$ [N]", "$v_{CC}$ [m/s]",
                                   "activation A [-]"), strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 1].legend(fontsize=8)
    if any(tr.excitation is not None for tr in trajs.values()):
        axes[1, 1].set_ylabel("activation A, excitation e [-]")
        axes[1, 1].legend(fontsize=7)
    fig.suptitle(title or "muscle quantities")
    return _save(fig, path)


def plot_fingertip(traj: Trajectory | Mapping[str, Trajectory], path: Path, *,
                   spirals: Mapping[str, np.ndarray] | None = None,
                   target_box: Sequence[float] | None = None, title: str = "") -> Path:
    """Fingertip path in the sagittal x-z plane [m], with spirals (label -> (n, 2) points)
    and the target box (x_min, x_max, z_min, z_max)."""
    trajs = traj if isinstance(traj, Mapping) else {traj.integrator: traj}
    fig, ax = _subplots(figsize=(6.5, 5.5))
    for s, (label, tr) in enumerate(trajs.items()):
        if tr.fingertip_m is None:
            continue
        tip = tr.fingertip_m
        ax.plot(tip[:, 0], tip[:, 2], color=_COLORS[s % len(_COLORS)], lw=2,
                label=f"fingertip ({label})")
        ax.plot(tip[0, 0], tip[0, 2], "o", color="k", ms=4)
        ax.plot(tip[-1, 0], tip[-1, 2], "s", color=_COLORS[s % len(_COLORS)], ms=5)
    for k, (label, pts) in enumerate((spirals or {}).items()):
        ax.plot(pts[:, 0], pts[:, 1], ls=("--", ":")[k % 2], color="0.3", lw=1.3, label=label)
    if target_box is not None:
        x0, x1, z0, z1 = target_box
        ax.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, fill=True, alpha=0.15,
                                   color="tab:purple", label="target"))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "fingertip trajectory")
    return _save(fig, path)


def plot_balance(trajs: Mapping[str, Trajectory] | Trajectory, path: Path,
                 title: str = "") -> Path:
    """Energy and angular momentum (norm) and their per-step balance errors (eq. 3, 4, 23)
    for each trajectory; the errors on a logarithmic scale."""
    trajs = trajs if isinstance(trajs, Mapping) else {trajs.integrator: trajs}
    fig, axes = _subplots(2, 2, figsize=(11, 7))
    for s, (label, tr) in enumerate(trajs.items()):
        c = _COLORS[s % len(_COLORS)]
        b = balance(tr)
        axes[0, 0].plot(tr.t_s, tr.energy_j - tr.work_j, color=c, label=label)
        axes[1, 0].semilogy(tr.t_s[1:], np.abs(b.energy_per_step_j) + 1e-30, color=c,
                            lw=0.8, label=label)
        if tr.angular_momentum is not None and b.momentum_per_step is not None:
            axes[0, 1].plot(tr.t_s, tr.angular_momentum[:, 1], color=c, label=f"{label}: L_y")
            axes[1, 1].semilogy(tr.t_s[1:], np.linalg.norm(b.momentum_per_step, axis=1)
                                + 1e-30, color=c, lw=0.8, label=label)
    axes[0, 0].set_ylabel("E - W [J]  (energy minus muscle work)")
    axes[1, 0].set_ylabel("|energy balance| per step [J]")
    axes[0, 1].set_ylabel("angular momentum L_y [N m s]")
    axes[1, 1].set_ylabel("|angular momentum balance| per step [N m s]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title or "energy and angular momentum balance")
    return _save(fig, path)


def plot_joints(traj: Trajectory | Mapping[str, Trajectory], path: Path, *,
                torques: Mapping[str, np.ndarray] | None = None,
                dof_names: Sequence[str] = (), title: str = "") -> Path:
    """Configuration coordinates q over time [rad or m] and actuator torques [N m or N].

    ``torques`` maps a label to an (N + 1, nu) array of the actuated degrees of freedom
    ``dof_names``; without it only the coordinates are drawn.
    """
    trajs = traj if isinstance(traj, Mapping) else {traj.integrator: traj}
    n_rows = 2 if torques else 1
    fig, axes = _subplots(n_rows, 1, figsize=(9, 3.6 * n_rows), sharex=True, squeeze=False)
    styles = ("-", "--", ":", "-.")
    for s, (label, tr) in enumerate(trajs.items()):
        for k in range(tr.q.shape[1]):
            axes[0, 0].plot(tr.t_s, tr.q[:, k], color=_COLORS[k % len(_COLORS)],
                            ls=styles[s % len(styles)], lw=1.4, label=f"q[{k}] ({label})")
    axes[0, 0].set_ylabel("q [rad, m]")
    for s, (label, tau) in enumerate((torques or {}).items()):
        t = next(iter(trajs.values())).t_s
        for k in range(tau.shape[1]):
            name = dof_names[k] if k < len(dof_names) else str(k)
            axes[1, 0].plot(t[:tau.shape[0]], tau[:, k], color=_COLORS[k % len(_COLORS)],
                            ls=styles[s % len(styles)], lw=1.4, label=f"{name} ({label})")
    if torques:
        axes[1, 0].set_ylabel("torque [N m, N]")
    axes[-1, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_title(title or "joints")
    return _save(fig, path)


def plot_contacts(traj: Trajectory, path: Path, title: str = "") -> Path:
    """Normal force and friction force magnitude [N], indentation [mm] and slip speed
    [mm/s] of every contact pair over time (a trajectory with contacts)."""
    if not traj.contact_names or traj.contact_normal_force_n is None:
        raise ResultError("the trajectory has no contacts to plot",
                          field="contact_names", value=(),
                          valid="a trajectory simulated or solved with contact pairs")
    fig, axes = _subplots(2, 2, figsize=(10, 7), sharex=True)
    friction = np.linalg.norm(traj.contact_friction_force_n, axis=2)
    for k, name in enumerate(traj.contact_names):
        kw = dict(color=_COLORS[k % len(_COLORS)], lw=1.4, label=name)
        axes[0, 0].plot(traj.t_s, traj.contact_normal_force_n[:, k], **kw)
        axes[0, 1].plot(traj.t_s, friction[:, k], **kw)
        axes[1, 0].plot(traj.t_s, 1e3 * traj.contact_indentation_m[:, k], **kw)
        axes[1, 1].plot(traj.t_s, 1e3 * traj.contact_slip_speed_m_s[:, k], **kw)
    for ax, lab in zip(axes.flat, ("normal force [N]", "friction force [N]",
                                   "indentation [mm]", "slip speed [mm/s]"), strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[1, 0].axhline(0.0, color="0.5", lw=0.8)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title or "contact forces")
    return _save(fig, path)
