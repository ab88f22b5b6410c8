"""``musclefinger export RESULT_DIR --format sto|csv``: trajectories and solutions as
OpenSim Storage (``.sto``) and CSV tables.

:func:`export_result` reads a result folder's ``trajectory.npz`` (``musclefinger
simulate``) or ``solution.npz`` (``musclefinger solve``) and writes three tables, each with
a ``time`` column [s]:

* ``<stem>_coordinates.{sto,csv}``: the generalised coordinates named after the joints,
  in the units OpenSim's motion files use (``inDegrees=yes``: rotations in degrees,
  translations in metres). A revolute or prismatic joint is one column named after the
  joint; a spherical joint (quaternion) is three columns ``<joint>_rx``, ``<joint>_ry``,
  ``<joint>_rz``, its body-fixed X-Y-Z rotation sequence (the convention of OpenSim's
  BallJoint); a free flyer adds ``<joint>_tx``, ``_ty``, ``_tz`` [m] before its rotations;
* ``<stem>_controls.{sto,csv}``: the muscles' controls, one column per muscle named after
  it, dimensionless (``inDegrees=no``). OpenSim's control of a muscle is its excitation:
  when the trajectory has excitations (``Trajectory.excitation``, a DMOCC solved with
  activation dynamics, a run driven by ``ActivationSchedule.from_excitation``) they are
  the controls; otherwise the activation A is (the excitation of a muscle without
  activation dynamics);
* ``<stem>_muscle_states.{sto,csv}``: per muscle ``<name>.dl_cc_m`` (CC elongation [m]),
  ``<name>.v_cc_m_s`` [m/s], ``<name>.l_mtc_m`` [m] and ``<name>.f_mtc_n`` [N], and, when
  the trajectory has excitations, ``<name>/activation`` (the activation A, dimensionless;
  OpenSim's name of a muscle's activation state) after them.

The Storage format is OpenSim's: a header of a name line and ``version=1``,
``nRows=``, ``nColumns=`` (the time column included), ``inDegrees=``, closed by
``endheader``, then one tab-separated line of column labels and one line per row. Files
are written atomically.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..checks import check_output_dir
from ..dynamics.trajectory import Trajectory
from ..errors import ParameterError, ResultError, UnknownNameError
from ..fileio import atomic_write_text
from ..model import BUNDLED, load_model

__all__ = ["FORMATS", "add_parser", "coordinate_table", "export_result", "format_table"]

FORMATS = ("sto", "csv")
_CANDIDATES = ("trajectory.npz", "solution.npz")


def _euler_xyz(quat_xyzw: np.ndarray) -> np.ndarray:
    """Body-fixed X-Y-Z angles [rad] of unit quaternions [x, y, z, w], shape (n, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(quat_xyzw).as_euler("XYZ")


def coordinate_table(model, traj: Trajectory) -> tuple[list[str], np.ndarray, list[bool]]:
    """Column labels, values (N+1, k) in OpenSim units, and which columns are rotations."""
    mdl = model.pin
    labels: list[str] = []
    cols: list[np.ndarray] = []
    rot: list[bool] = []
    q = traj.q
    for i in range(1, mdl.njoints):
        j, name = mdl.joints[i], mdl.names[i]
        short = j.shortname()
        iq = j.idx_q
        if short == "JointModelSpherical" or short == "JointModelFreeFlyer":
            if short == "JointModelFreeFlyer":
                labels += [f"{name}_tx", f"{name}_ty", f"{name}_tz"]
                cols += [q[:, iq + k] for k in range(3)]
                rot += [False] * 3
                iq += 3
            ang = _euler_xyz(q[:, iq:iq + 4])
            labels += [f"{name}_rx", f"{name}_ry", f"{name}_rz"]
            cols += [np.degrees(ang[:, k]) for k in range(3)]
            rot += [True] * 3
        elif j.nq == 1:
            is_rot = short.startswith("JointModelR")
            labels.append(name)
            cols.append(np.degrees(q[:, iq]) if is_rot else q[:, iq])
            rot.append(is_rot)
        else:
            raise ParameterError("this joint type has no OpenSim coordinate export",
                                 element=name, value=short,
                                 valid="revolute, prismatic, spherical, free-flyer joints")
    return labels, np.column_stack(cols) if cols else np.zeros((q.shape[0], 0)), rot


def format_table(name: str, t_s: np.ndarray, labels: list[str], values: np.ndarray, *,
                 fmt: str, in_degrees: bool) -> str:
    """One table as the text of a ``.sto`` (OpenSim Storage) or ``.csv`` file."""
    rows = np.column_stack([t_s, values]) if values.size else t_s[:, None]
    head = ["time", *labels]
    body = [("\t" if fmt == "sto" else ",").join(f"{x:.17g}" for x in row) for row in rows]
    if fmt == "csv":
        return "\n".join([",".join(head), *body]) + "\n"
    header = [name, "version=1", f"nRows={rows.shape[0]}", f"nColumns={len(head)}",
              f"inDegrees={'yes' if in_degrees else 'no'}", "endheader"]
    return "\n".join([*header, "\t".join(head), *body]) + "\n"


def _find(result_dir: Path) -> Path:
    result_dir = Path(result_dir)
    if result_dir.is_file() and result_dir.suffix == ".npz":
        return result_dir
    if not result_dir.is_dir():
        raise ResultError("result folder not found", file=result_dir,
                          valid="a folder written by musclefinger simulate or solve")
    for cand in _CANDIDATES:
        if (result_dir / cand).is_file():
            return result_dir / cand
    found = sorted(p.name for p in result_dir.glob("*.npz"))
    if len(found) == 1:
        return result_dir / found[0]
    raise ResultError("the result folder holds no trajectory to export", file=result_dir,
                      value=found or None, valid=" or ".join(_CANDIDATES))


def export_result(result_dir: Path, fmt: str = "sto", out: Path | None = None,
                  model=None) -> list[Path]:
    """Write the coordinate, control and muscle-state tables of a result (module docstring).

    ``model``: the :class:`~musclefinger.Model` the result was computed on; default the
    bundled model of the trajectory's name. ``out``: the folder to write to (default the
    result folder). Returns the files written.
    """
    if fmt not in FORMATS:
        raise UnknownNameError("export format", str(fmt), FORMATS)
    src = _find(result_dir)
    traj = Trajectory.load(src)
    if model is None:
        if traj.model not in BUNDLED:
            raise ResultError("the result's model is not a bundled one; pass model=",
                              file=src, value=traj.model, valid=", ".join(BUNDLED))
        model = load_model(traj.model)
    if traj.q.shape[1] != model.nq:
        raise ResultError("the trajectory does not fit the model", file=src, field="q",
                          value=f"shape {traj.q.shape}", valid=f"(n, nq = {model.nq})")
    folder = Path(out) if out is not None else src.parent
    stem = src.stem
    labels, coords, _ = coordinate_table(model, traj)
    names = list(traj.muscle_names)
    states, state_labels = [], []
    for k, m in enumerate(names):
        for field, arr in (("dl_cc_m", traj.dl_cc_m), ("v_cc_m_s", traj.v_cc_m_s),
                           ("l_mtc_m", traj.l_mtc_m), ("f_mtc_n", traj.f_mtc_n)):
            state_labels.append(f"{m}.{field}")
            states.append(arr[:, k])
        if traj.excitation is not None:
            state_labels.append(f"{m}/activation")
            states.append(traj.activation[:, k])
    controls = traj.activation if traj.excitation is None else traj.excitation
    tables = [
        (f"{stem}_coordinates", labels, coords, True),
        (f"{stem}_controls", names, np.asarray(controls).reshape(traj.t_s.size, -1),
         False),
        (f"{stem}_muscle_states", state_labels,
         np.column_stack(states) if states else np.zeros((traj.t_s.size, 0)), False),
    ]
    written = []
    for name, lab, vals, deg in tables:
        path = folder / f"{name}.{fmt}"
        atomic_write_text(path, format_table(name, traj.t_s, lab, vals, fmt=fmt,
                                             in_degrees=deg))
        written.append(path)
    return written


def add_parser(sub: argparse._SubParsersAction):
    """Add the ``export`` sub-command; returns its runner."""
    p = sub.add_parser(
        "export", help="write a result's trajectory as OpenSim .sto or CSV tables",
        description="Write the coordinates (named after the joints, degrees), the muscle "
        "controls (the excitations where the result has them, else the activations) and "
        "the muscle states (with the activations where the controls are excitations) of "
        "a result folder's trajectory.npz or solution.npz as OpenSim Storage (.sto) or "
        "CSV files.")
    p.add_argument("result", type=Path, help="a result folder (or an .npz file)")
    p.add_argument("--format", choices=FORMATS, default="sto", help="sto (default) or csv")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: the result folder)")
    return _run


def _run(args: argparse.Namespace) -> int:
    if args.out is not None:
        check_output_dir(args.out)
    for path in export_result(args.result, args.format, args.out):
        print(f"wrote {path}")
    return 0
