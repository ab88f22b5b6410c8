"""The muscle-set file: routing and Hill parameters in a small, human-editable TOML file.

Format (``format = "musclefinger-muscles"``, ``version = 1``)::

    format = "musclefinger-muscles"
    version = 1
    model = "finger.urdf"            # informative: the model the file was written for

    muscle_model = "maas2011"        # optional: "degroote2016" maps every muscle's [CC]
                                     # parameters onto De Groote et al. 2016's curves
                                     # (DeGrooteParameters.from_hill); default the paper's

    [hill]                           # shared Hill parameters, SI, HillParameters field
    f_im_n = 2.4                     # names; omitted fields take Table 1 defaults

    [activation]                     # optional: the muscles' excitation-activation
    tau_activation_s = 0.015         # dynamics (De Groote et al. 2016), ActivationDynamics
    tau_deactivation_s = 0.060       # field names, each optional (omitted: its default);
    smoothing = 10.0                 # without the table the set states none

    [[muscles]]
    name = "MFDP"
    role = "flexor"                  # free text
    description = "..."              # free text
    tendon_length_m = 0.0            # inextensible tendon in series [m] (optional, 0)
    hill = { l_mslack_m = 0.0448 }   # optional per-muscle overrides of [hill]
    points = [                       # origin, via points, insertion (>= 2)
      { frame = "hand", position_m = [-0.02, 0.0, -0.0101] },
      # a wrapping cylinder (pulley) between two points: fixed in a frame, radius [m],
      # axis and the side the tendon runs on (in that frame), a point of the axis [m]
      { frame = "mcp", wrap_radius_m = 0.0101, axis = [0.0, 1.0, 0.0],
        side = [0.0, 0.0, -1.0], centre_m = [0.0, 0.0, 0.0] },
      { frame = "proximal", position_m = [0.005, 0.0, -0.0101] },
    ]

Passive joint properties (:mod:`musclefinger.passive`) of the model as actuated, optional::

    [[passive]]
    joint = "pip"                    # a revolute or spherical joint of the model
    dof = "flexion"                  # spherical joints also "abduction", "axial"
    lower_rad = -0.1                 # the range [rad]
    upper_rad = 1.9
    limit_moment_nm = 0.05           # elastic moment at a limit [N m] (0: none)
    width_rad = 0.1                  # it grows by e per width beyond a limit [rad]
    upper_limit_moment_nm = 0.03     # optional: the upper limit's own moment [N m]
    upper_width_rad = 0.2            # optional: the upper limit's own width [rad]
    damping_nm_s_rad = 1e-4          # damping [N m s/rad] (0: none)

:func:`load_passive` reads them from a muscle file or from a passive file
(``format = "musclefinger-passive"``, only ``[[passive]]`` tables; its ``model`` line is
informative, as in a muscle file: the tables are checked against the model they are
loaded for). Bundled passive sets that are no model's default are named in
:data:`BUNDLED_PASSIVE_SETS`.

The ``[activation]`` constants are the set's
(:attr:`~musclefinger.muscles.path.MuscleSet.activation_dynamics`); the DMOCC uses them
where its problem leaves them unset (the precedence is written once, in
:meth:`musclefinger.ocp.problem.MuscleOptions.activation_constants`).

A misspelt or missing field is a :class:`~musclefinger.errors.MuscleFileError` that names
the file, the field and the closest valid name. Python's ``tomllib`` reads TOML but does not
write it, so the small writer for this schema is written here.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import MuscleFileError, MuscleFingerError, closest
from ..fileio import atomic_write_text, read_toml
from ..model import BUNDLED, bundled_dir, bundled_path
from ..model.mjcf import is_mjcf
from ..model.myo import MYO_MODELS
from ..passive import passive_from_tables
from .activation_dynamics import ActivationDynamics
from .degroote2016 import MUSCLE_MODELS
from .hill import HillParameters, with_muscle_model
from .mjcf_tendons import mjcf_muscles
from .path import Muscle, MuscleSet, PathPoint, WrapCylinder

if TYPE_CHECKING:
    from ..model import Model

__all__ = ["load_muscles", "save_muscles", "read_muscle_file", "read_activation",
           "default_muscle_file", "toml_value", "load_passive", "save_passive"]

FORMAT = "musclefinger-muscles"
VERSION = 1
_TOP = {"format", "version", "model", "hill", "muscles", "description", "passive",
        "muscle_model",
        "activation"}
_MUSCLE = {"name", "role", "description", "tendon_length_m", "hill", "points"}
_POINT = {"frame", "position_m"}
_WRAP = {"frame", "wrap_radius_m", "axis", "side", "centre_m"}
_HILL = {f.name for f in dataclasses.fields(HillParameters)}
_ACTIVATION = tuple(f.name for f in dataclasses.fields(ActivationDynamics))


def _check_keys(table: dict, allowed: set[str], where: str, file: Path | None) -> None:
    for key in table:
        if key not in allowed:
            guess = closest(key, allowed)
            raise MuscleFileError(
                f"unknown field {key!r} in {where}", file=file, field=f"{where}.{key}",
                value=key, valid=", ".join(sorted(allowed)),
                hint=f"did you mean {guess!r}?" if guess else None,
            )


def _require(table: dict, key: str, where: str, file: Path | None) -> Any:
    if key not in table:
        guess = closest(key, table.keys())
        raise MuscleFileError(
            f"missing field {key!r} in {where}", file=file, field=f"{where}.{key}",
            hint=f"found {guess!r}: misspelt?" if guess else None,
        )
    return table[key]


def _table(value: Any, where: str, file: Path | None, what: str) -> dict:
    if not isinstance(value, dict):
        raise MuscleFileError(f"{where} must be a table ({what})", file=file, field=where,
                              value=value)
    return value


def _hill(base: HillParameters, overrides: dict, where: str, file: Path | None) -> HillParameters:
    _table(overrides, where, file, "Hill parameter names = numbers")
    _check_keys(overrides, _HILL, where, file)
    for k, v in overrides.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MuscleFileError(
                "Hill parameters must be finite numbers", file=file, field=f"{where}.{k}",
                value=v,
            )
    try:
        return dataclasses.replace(base, **{k: float(v) for k, v in overrides.items()})
    except MuscleFingerError as exc:
        raise MuscleFileError(
            f"invalid Hill parameter: {exc.message}", file=file,
            field=f"{where}.{exc.field}" if exc.field else where, value=exc.value,
            valid=exc.valid,
        ) from exc


def _activation(table: Any, file: Path | None) -> ActivationDynamics | None:
    """The ``[activation]`` table as :class:`ActivationDynamics` (None without one)."""
    if table is None:
        return None
    _table(table, "activation", file, "activation dynamics constant names = numbers")
    _check_keys(table, set(_ACTIVATION), "activation", file)
    for k, v in table.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v <= 0:
            raise MuscleFileError("activation dynamics constants must be positive finite "
                                  "numbers", file=file, field=f"activation.{k}", value=v,
                                  valid="a number > 0" + (" [s]" if k.endswith("_s") else ""))
    return ActivationDynamics(**{k: float(v) for k, v in table.items()})


def read_activation(path: str | os.PathLike) -> ActivationDynamics | None:
    """The ``[activation]`` constants of a muscle-set file (None if it has no table)."""
    return _read(Path(path))[2]


def read_muscle_file(path: str | os.PathLike) -> list[Muscle]:
    """Read a muscle-set file into :class:`Muscle` objects (not yet bound to a model)."""
    return _read(Path(path))[0]


def _read(path: Path) -> tuple[list[Muscle], list, ActivationDynamics | None]:
    """The muscles of a muscle file, its ``[[passive]]`` tables (unchecked) and its
    ``[activation]`` constants (None without the table)."""
    doc = read_toml(path, MuscleFileError, "muscle file")
    fmt = _require(doc, "format", "the file", path)
    if fmt != FORMAT:
        raise MuscleFileError("not a musclefinger muscle file", file=path, field="format",
                              value=fmt, valid=repr(FORMAT))
    _check_keys(doc, _TOP, "the file", path)
    if doc.get("version", VERSION) != VERSION:
        raise MuscleFileError("unsupported version", file=path, field="version",
                              value=doc.get("version"), valid=str(VERSION))
    shared = _hill(HillParameters(), doc.get("hill", {}), "hill", path)
    activation = _activation(doc.get("activation"), path)
    muscle_model = doc.get("muscle_model", "maas2011")
    if muscle_model not in MUSCLE_MODELS:
        raise MuscleFileError("unknown muscle model", file=path, field="muscle_model",
                              value=muscle_model, valid=", ".join(MUSCLE_MODELS))
    muscles_doc = _require(doc, "muscles", "the file", path)
    if not isinstance(muscles_doc, list) or not muscles_doc:
        raise MuscleFileError("'muscles' must be a non-empty array of tables ([[muscles]])",
                              file=path, field="muscles")
    out = []
    for i, md in enumerate(muscles_doc):
        where = f"muscles[{i}]"
        _table(md, where, path, "[[muscles]]")
        _check_keys(md, _MUSCLE, where, path)
        name = _require(md, "name", where, path)
        where = f"muscles[{i}] ({name})"
        hill = _hill(shared, md.get("hill", {}), f"{where}.hill", path)
        pts_doc = _require(md, "points", where, path)
        if not isinstance(pts_doc, list):
            raise MuscleFileError("points must be an array of tables", file=path,
                                  field=f"{where}.points", value=pts_doc)
        points = []
        for k, pd in enumerate(pts_doc):
            pw = f"{where}.points[{k}]"
            if not isinstance(pd, dict):
                raise MuscleFileError("a point must be a table {frame = ..., position_m = [...]}",
                                      file=path, field=pw, value=pd)
            if "wrap_radius_m" in pd:
                _check_keys(pd, _WRAP, pw, path)
                points.append(WrapCylinder(
                    str(_require(pd, "frame", pw, path)), pd["wrap_radius_m"],
                    pd.get("axis", (0.0, 1.0, 0.0)), pd.get("side", (0.0, 0.0, -1.0)),
                    pd.get("centre_m", (0.0, 0.0, 0.0))))
                continue
            _check_keys(pd, _POINT, pw, path)
            points.append(PathPoint(str(_require(pd, "frame", pw, path)),
                                    _require(pd, "position_m", pw, path)))
        try:
            muscle = Muscle(
                name=name, points=tuple(points), hill=hill,
                tendon_length_m=md.get("tendon_length_m", 0.0),
                role=str(md.get("role", "")), description=str(md.get("description", "")),
            )
        except MuscleFingerError as exc:
            raise MuscleFileError(exc.message, file=path, field=f"{where}.{exc.field}",
                                  value=exc.value, valid=exc.valid) from exc
        if muscle_model != muscle.hill.model:
            try:
                muscle = dataclasses.replace(
                    muscle, hill=with_muscle_model(hill, muscle_model, muscle.tendon_length_m),
                    tendon_length_m=0.0)
            except MuscleFingerError as exc:
                raise MuscleFileError(f"the [CC] muscle has no {muscle_model} form: "
                                      f"{exc.message}", file=path,
                                      field=f"{where}.hill.{exc.field}", value=exc.value,
                                      valid=exc.valid) from exc
        out.append(muscle)
    passive = doc.get("passive", [])
    if not isinstance(passive, list):
        raise MuscleFileError("'passive' must be an array of tables ([[passive]])", file=path,
                              field="passive", value=passive)
    return out, passive, activation


def default_muscle_file(model: Model) -> Path | None:
    """The muscle file beside a model's URDF (``<stem>_muscles.toml``), if there is one; for
    a model loaded from MJCF with spatial tendons, its MJCF file."""
    doc = getattr(model, "mjcf", None)
    if doc is not None:
        return doc.path if doc.tendons else None
    if model.source is None:
        return None
    cand = model.source.with_name(f"{model.source.stem}_muscles.toml")
    return cand if cand.is_file() else None


def _is_mjcf_source(model: Model, src) -> bool:
    """Whether the muscles come from the model's MJCF tendons: no file and an MJCF model,
    the model's own MJCF file, or its MyoSuite name."""
    doc = getattr(model, "mjcf", None)
    if src is None:
        return doc is not None
    if not isinstance(src, (str, os.PathLike)):
        return False
    s = os.fspath(src)
    if s in MYO_MODELS:
        if doc is None or model.name != s:
            raise MuscleFileError(f"the {s} muscle set needs the {s} model", field="model",
                                  value=model.name, valid=f"load_model({s!r})")
        return True
    p = Path(s)
    if not is_mjcf(p):
        return False
    if doc is None or p.resolve() != doc.path:
        raise MuscleFileError(
            "MJCF tendons are read from the MJCF file the model was loaded from", file=p,
            valid=f"load_muscles(load_model({s!r}), {s!r})")
    return True


def load_muscles(model: Model, path_or_bundled_name: str | os.PathLike | None = None) -> MuscleSet:
    """Load a muscle set for ``model``.

    Parameters
    ----------
    model:
        The :class:`musclefinger.Model` the muscles are routed over.
    path_or_bundled_name:
        A muscle file, a bundled model name (``"finger"``, ``"arm"``: their muscle sets),
        or None for the file beside the model's URDF. For a model loaded from MJCF: None,
        its MJCF file or its MyoSuite name (``"myohand"``) import its spatial tendons
        and muscle actuators (:mod:`musclefinger.muscles.mjcf_tendons`).

    For a model with locked joints (:func:`~musclefinger.lock_joints`) the set is loaded
    for its full model and carried over (:meth:`MuscleSet.on_model`): the same muscles
    and parameters whichever joints are locked.
    """
    if getattr(model, "full", None) is not None:
        return load_muscles(model.full, path_or_bundled_name).on_model(model)

    if _is_mjcf_source(model, path_or_bundled_name):
        return mjcf_muscles(model)
    if path_or_bundled_name is None:
        path = default_muscle_file(model)
        if path is None:
            raise MuscleFileError(
                "the model has no muscle file beside it", file=model.source,
                valid=f"a file named {model.source.stem if model.source else '<model>'}"
                "_muscles.toml beside the URDF, or an explicit path",
            )
    elif not isinstance(path_or_bundled_name, (str, os.PathLike)):
        raise MuscleFileError("a muscle set is a file path or a bundled name",
                              field="path_or_bundled_name",
                              value=type(path_or_bundled_name).__name__,
                              valid="a .toml path, " + ", ".join(BUNDLED) + " or None")
    elif os.fspath(path_or_bundled_name) in BUNDLED:
        path = bundled_path(os.fspath(path_or_bundled_name), "_muscles.toml")
    else:
        path = Path(path_or_bundled_name)

    muscles, passive_tables, activation = _read(Path(path))
    try:
        passive = passive_from_tables(model, passive_tables, file=path) if passive_tables \
            else None
        return MuscleSet(model, muscles, passive=passive, activation_dynamics=activation)
    except MuscleFingerError as exc:
        exc.with_file(path)
        raise


# --------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------
def _toml_char(c: str) -> str:
    if c == "\\":
        return "\\\\"
    if c == '"':
        return '\\"'
    if c == "\n":
        return "\\n"
    if c < " " or c == "\x7f":  # control characters must be escaped in TOML strings
        return f"\\u{ord(c):04x}"
    return c


def toml_value(v: Any) -> str:
    """A Python value (bool, number, string, list, dict) as a TOML inline value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + "".join(_toml_char(c) for c in v) + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _hill_diff(p: HillParameters, base: HillParameters) -> dict[str, float]:
    return {f.name: getattr(p, f.name) for f in dataclasses.fields(HillParameters)
            if getattr(p, f.name) != getattr(base, f.name)}


def save_muscles(
    muscles: MuscleSet | Sequence[Muscle], path: str | os.PathLike, *, model_name: str = "",
    header: str = "", passive=None, activation_dynamics: ActivationDynamics | None = None,
) -> Path:
    """Write muscles to a muscle-set file (atomically); reading it back gives equal objects.

    Hill parameters shared by all muscles go to ``[hill]`` (as differences from Table 1),
    the rest to each muscle's ``hill`` table. ``passive`` (a sequence of
    :class:`~musclefinger.passive.PassiveDof`; default: those of a given MuscleSet) goes
    to ``[[passive]]`` tables. ``activation_dynamics`` (default: those of a given
    MuscleSet) goes to ``[activation]``, all three constants; without it (None) the
    file has no such table.
    """
    if passive is None and isinstance(muscles, MuscleSet) and muscles.passive is not None:
        passive = muscles.passive.dofs
    if activation_dynamics is None and isinstance(muscles, MuscleSet):
        activation_dynamics = muscles.activation_dynamics
    ms = tuple(muscles.muscles if isinstance(muscles, MuscleSet) else muscles)
    for m in ms:
        if not isinstance(m.hill, HillParameters):
            raise MuscleFileError(
                f"muscle {m.name!r} is a {m.hill.model} muscle; the file holds [CC] "
                "parameters and names the model the set is mapped to", file=path,
                element=m.name, field="hill", value=m.hill.model,
                valid="save the [CC] set and write muscle_model = \"degroote2016\" in it")
    table1 = HillParameters()
    diffs = [_hill_diff(m.hill, table1) for m in ms]
    shared = {k: v for k, v in diffs[0].items() if all(d.get(k) == v for d in diffs)} if ms else {}
    try:
        shared_p = dataclasses.replace(table1, **shared)
    except MuscleFingerError:  # e.g. a shared l4 below Table 1's l3: not valid alone
        shared, shared_p = {}, table1
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines += [f'format = "{FORMAT}"', f"version = {VERSION}"]
    if model_name:
        lines.append(f"model = {toml_value(model_name)}")
    lines += ["", "[hill]"] + [f"{k} = {toml_value(v)}" for k, v in shared.items()]
    if activation_dynamics is not None:
        lines += ["", "[activation]"] + [
            f"{k} = {toml_value(float(getattr(activation_dynamics, k)))}" for k in _ACTIVATION]
    for m in ms:
        lines += ["", "[[muscles]]", f"name = {toml_value(m.name)}"]
        if m.role:
            lines.append(f"role = {toml_value(m.role)}")
        if m.description:
            lines.append(f"description = {toml_value(m.description)}")
        lines.append(f"tendon_length_m = {toml_value(m.tendon_length_m)}")
        own = _hill_diff(m.hill, shared_p)
        if own:
            lines.append(f"hill = {toml_value(own)}")
        lines.append("points = [")
        for p in m.points:
            if not isinstance(p, (PathPoint, WrapCylinder)):
                raise MuscleFileError(
                    f"muscle {m.name!r} has a {type(p).__name__}, which the muscle file "
                    "format does not hold (MJCF tendons are read from their MJCF file)",
                    file=path, element=m.name, field="points",
                    valid="points and wrapping cylinders")
            if isinstance(p, WrapCylinder):
                lines.append(f"  {{ frame = {toml_value(p.frame)}, "
                             f"wrap_radius_m = {toml_value(p.radius_m)}, "
                             f"axis = {toml_value(list(p.axis))}, "
                             f"side = {toml_value(list(p.side))}, "
                             f"centre_m = {toml_value(list(p.centre_m))} }},")
                continue
            lines.append(f"  {{ frame = {toml_value(p.frame)}, "
                         f"position_m = {toml_value(list(p.position_m))} }},")
        lines.append("]")
    for d in passive or ():
        lines += ["", "[[passive]]"] + [f"{k} = {toml_value(v)}"
                                        for k, v in d.as_table().items()]
    return atomic_write_text(Path(path), "\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------
# passive joint properties
# --------------------------------------------------------------------------------------
PASSIVE_FORMAT = "musclefinger-passive"
_PASSIVE_TOP = {"format", "version", "model", "description", "passive"}
#: Bundled passive sets that are no model's default, by name (``models/urdf/<name>_passive
#: .toml``, see ``models/README.md``): ``"kamper2002"``, MCP flexion, PIP and DIP fitted to
#: Kamper et al. 2002 (J Biomech 35:1581, Table 2), for the ``finger`` and ``index7``
#: skeletons (same joints and ranges).
BUNDLED_PASSIVE_SETS = ("kamper2002",)


def load_passive(model: Model, path_or_bundled_name: str | os.PathLike):
    """Passive joint properties for ``model`` (:class:`~musclefinger.passive.PassiveJoints`).

    ``path_or_bundled_name`` is a passive file (``format = "musclefinger-passive"``: only
    ``[[passive]]`` tables), a muscle file (its ``[[passive]]`` tables), or a bundled name:
    ``"finger"`` (``finger_passive.toml``, off by default for the paper's finger) or
    ``"index7"`` (the tables of its muscle file), the models' defaults; or a bundled set of
    :data:`BUNDLED_PASSIVE_SETS` (``"kamper2002"``: the published set for ``finger`` and
    ``index7``). Use them with ``muscles.with_passive(load_passive(model, ...))``.
    """
    name = os.fspath(path_or_bundled_name) if isinstance(path_or_bundled_name,
                                                        (str, os.PathLike)) else None
    if name is None:
        raise MuscleFileError("a passive set is a file path or a bundled name",
                              field="path_or_bundled_name",
                              value=type(path_or_bundled_name).__name__,
                              valid="a .toml path or " + ", ".join(BUNDLED
                                                                    + BUNDLED_PASSIVE_SETS))
    if name in BUNDLED_PASSIVE_SETS:
        path = bundled_dir() / f"{name}_passive.toml"
    elif name in BUNDLED:
        path = bundled_path(name, "_passive.toml")
        if not path.is_file():
            path = bundled_path(name, "_muscles.toml")
    else:
        path = Path(name)
        if not path.exists() and path.suffix == "" and os.sep not in name:
            raise MuscleFileError("neither a bundled passive set nor a file",
                                  field="path_or_bundled_name", value=name,
                                  valid="a .toml path or " + ", ".join(BUNDLED
                                                                       + BUNDLED_PASSIVE_SETS))
    doc = read_toml(path, MuscleFileError, "passive file")
    fmt = _require(doc, "format", "the file", path)
    if fmt == FORMAT:
        tables = _read(path)[1]
    elif fmt == PASSIVE_FORMAT:
        _check_keys(doc, _PASSIVE_TOP, "the file", path)
        if doc.get("version", VERSION) != VERSION:
            raise MuscleFileError("unsupported version", file=path, field="version",
                                  value=doc.get("version"), valid=str(VERSION))
        tables = doc.get("passive", [])
        if not isinstance(tables, list):
            raise MuscleFileError("'passive' must be an array of tables ([[passive]])",
                                  file=path, field="passive", value=tables)
    else:
        raise MuscleFileError("not a musclefinger passive or muscle file", file=path,
                              field="format", value=fmt,
                              valid=f"{PASSIVE_FORMAT!r} or {FORMAT!r}")
    if not tables:
        raise MuscleFileError("the file has no [[passive]] tables", file=path,
                              field="passive", valid="at least one [[passive]] table")
    return passive_from_tables(model, tables, file=path)


def save_passive(passive, path: str | os.PathLike, *, model_name: str = "",
                 header: str = "") -> Path:
    """Write passive joint properties (PassiveDof sequence) to a passive file, atomically."""
    dofs = passive.dofs if hasattr(passive, "dofs") else tuple(passive)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines += [f'format = "{PASSIVE_FORMAT}"', f"version = {VERSION}"]
    if model_name:
        lines.append(f"model = {toml_value(model_name)}")
    for d in dofs:
        lines += ["", "[[passive]]"] + [f"{k} = {toml_value(v)}"
                                        for k, v in d.as_table().items()]
    return atomic_write_text(Path(path), "\n".join(lines) + "\n")
